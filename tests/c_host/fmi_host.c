/*
 * fmi_host -- a small FMI 2.0 co-simulation host in plain C, for the flexase tests.
 *
 * Loads the plant and the controller FMU (unpacked folders) into one process with
 * dlopen, connects them by name from their modelDescription.xml (every controller input
 * is fed by the plant output of that name, every controller output feeds the plant input
 * of that name), runs the closed loop with the handshake and the Gauss-Seidel scheme of
 * flexase.cosim (plant first), frees both instances and unloads both binaries.
 *
 *   fmi_host [--step H] [--t-end T] [--logging on|off] [--csv FILE] [--set NAME=VALUE]...
 *            [--hostile] [--inputs-after-init] PLANT_DIR CONTROLLER_DIR
 *
 * --set gives plant parameters (Real, Integer or Boolean, by the model description).
 * With start_at_trim, the plant inputs that have a calculated parameter trim.<input> and are
 * not given by --set get its value in initialisation mode (as flexase.cosim does).
 * --inputs-after-init only initialises both FMUs with nothing set but --set, prints
 * "input <role> <name> start <start> value <value after initialisation>" for every input
 * and exits.
 * --hostile calls fmi2Get/Set Real/Integer/Boolean/String on value reference 9999 and on a
 * reference of another type, on both instances, after instantiation and again after
 * initialisation, prints "hostile <call> -> <status>" for each, and exits 3 if one is fatal.
 * --logging off instantiates with loggingOn = false and calls fmi2SetDebugLogging(false).
 * Writes the trajectory (time, plant outputs, controller outputs, diverged) to --csv with
 * 17 significant digits.  Exit status: 0 done, 1 usage or model-description problem,
 * 2 a binary that does not load or an instance that is not created, 3 an FMI call that
 * returned a status other than fmi2OK.  Nothing here is specific to flexase but the
 * parameter name start_at_trim, the plant's trim.* and the controller's y0.* / u0.* parameters.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the FMI 2.0 types this host needs (FMI 2.0 standard, section 2.1) ---------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef struct {
    fmi2Component (*instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                 const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*freeInstance)(fmi2Component);
    fmi2Status (*setDebugLogging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Status (*setupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*enterInitializationMode)(fmi2Component);
    fmi2Status (*exitInitializationMode)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*getReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*setReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*getInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*setInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*getBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*setBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*getString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*setString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*doStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
} Api;

/* ---- model description ----------------------------------------------------------------- */
typedef struct {
    char name[256], causality[32], type[16], start[64];
    fmi2ValueReference vr;
} Var;

typedef struct {
    const char *role;
    char dir[4096], identifier[256], guid[128];
    Var *vars;
    int n_vars;
    void *lib;
    Api api;
    fmi2Component c;
} Fmu;

static int fail(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs("fmi_host: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    return code;
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = malloc((size_t)n + 1);
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) { free(text); text = NULL; }
    if (text) text[n] = '\0';
    fclose(f);
    return text;
}

/* Value of attribute `name` in the tag starting at `tag` (up to its '>'), quotes honoured. */
static int attribute(const char *tag, const char *name, char *out, size_t size) {
    size_t len = strlen(name);
    const char *p = tag;
    while (*p && *p != '>') {
        if (*p == '"' || *p == '\'') {                 /* skip a quoted value */
            char q = *p++;
            while (*p && *p != q) p++;
            if (*p) p++;
            continue;
        }
        if ((p == tag || p[-1] == ' ' || p[-1] == '\t' || p[-1] == '\n' || p[-1] == '\r')
            && strncmp(p, name, len) == 0 && p[len] == '=' && (p[len + 1] == '"' || p[len + 1] == '\'')) {
            char q = p[len + 1];
            const char *v = p + len + 2, *e = strchr(v, q);
            if (!e) return 0;
            size_t n = (size_t)(e - v) < size - 1 ? (size_t)(e - v) : size - 1;
            memcpy(out, v, n);
            out[n] = '\0';
            return 1;
        }
        p++;
    }
    return 0;
}

static const char *tag_end(const char *p) {          /* the '>' closing the tag at p */
    while (*p && *p != '>') {
        if (*p == '"' || *p == '\'') { char q = *p++; while (*p && *p != q) p++; if (!*p) break; }
        p++;
    }
    return p;
}

static int read_model_description(Fmu *fmu) {
    char path[4200];
    snprintf(path, sizeof path, "%s/modelDescription.xml", fmu->dir);
    char *xml = read_file(path);
    if (!xml) return fail(1, "%s: cannot read %s", fmu->role, path);
    const char *root = strstr(xml, "<fmiModelDescription");
    const char *cs = strstr(xml, "<CoSimulation");
    if (!root || !cs || !attribute(root, "guid", fmu->guid, sizeof fmu->guid)
        || !attribute(cs, "modelIdentifier", fmu->identifier, sizeof fmu->identifier)) {
        free(xml);
        return fail(1, "%s: %s has no guid or no CoSimulation modelIdentifier", fmu->role, path);
    }
    int cap = 64;
    fmu->vars = calloc((size_t)cap, sizeof(Var));
    for (const char *p = strstr(xml, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        if (fmu->n_vars == cap) fmu->vars = realloc(fmu->vars, (size_t)(cap *= 2) * sizeof(Var));
        Var *v = &fmu->vars[fmu->n_vars];
        memset(v, 0, sizeof *v);
        char vr[32] = "";
        if (!attribute(p, "name", v->name, sizeof v->name) || !attribute(p, "valueReference", vr, sizeof vr)) {
            free(xml);
            return fail(1, "%s: a ScalarVariable without name or valueReference", fmu->role);
        }
        v->vr = (fmi2ValueReference)strtoul(vr, NULL, 10);
        if (!attribute(p, "causality", v->causality, sizeof v->causality)) strcpy(v->causality, "local");
        const char *t = strchr(tag_end(p), '<');
        if (t) {
            size_t n = strcspn(t + 1, " \t\r\n/>");
            if (n < sizeof v->type) { memcpy(v->type, t + 1, n); v->type[n] = '\0'; }
            attribute(t, "start", v->start, sizeof v->start);
        }
        fmu->n_vars++;
    }
    free(xml);
    return 0;
}

static Var *find(Fmu *fmu, const char *name) {
    for (int i = 0; i < fmu->n_vars; i++)
        if (strcmp(fmu->vars[i].name, name) == 0) return &fmu->vars[i];
    return NULL;
}

/* ---- loading ----------------------------------------------------------------------------- */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    /* printed as it is: a message is not used as a format string */
    printf("[log %s %s %s] %s\n", instance ? instance : "?",
           (unsigned)status < 6 ? names[status] : "?", category ? category : "", message ? message : "");
    fflush(stdout);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int load(Fmu *fmu) {
    char path[4600];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", fmu->dir, fmu->identifier);
    fmu->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->lib) return fail(2, "%s: cannot load %s: %s", fmu->role, path, dlerror());
    struct { const char *name; void **slot; } table[] = {
        {"fmi2Instantiate", (void **)&fmu->api.instantiate},
        {"fmi2FreeInstance", (void **)&fmu->api.freeInstance},
        {"fmi2SetDebugLogging", (void **)&fmu->api.setDebugLogging},
        {"fmi2SetupExperiment", (void **)&fmu->api.setupExperiment},
        {"fmi2EnterInitializationMode", (void **)&fmu->api.enterInitializationMode},
        {"fmi2ExitInitializationMode", (void **)&fmu->api.exitInitializationMode},
        {"fmi2Terminate", (void **)&fmu->api.terminate},
        {"fmi2GetReal", (void **)&fmu->api.getReal},
        {"fmi2SetReal", (void **)&fmu->api.setReal},
        {"fmi2GetInteger", (void **)&fmu->api.getInteger},
        {"fmi2SetInteger", (void **)&fmu->api.setInteger},
        {"fmi2GetBoolean", (void **)&fmu->api.getBoolean},
        {"fmi2SetBoolean", (void **)&fmu->api.setBoolean},
        {"fmi2GetString", (void **)&fmu->api.getString},
        {"fmi2SetString", (void **)&fmu->api.setString},
        {"fmi2DoStep", (void **)&fmu->api.doStep},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
        *table[i].slot = dlsym(fmu->lib, table[i].name);
        if (!*table[i].slot) return fail(2, "%s: %s has no %s", fmu->role, path, table[i].name);
    }
    return 0;
}

static int instantiate(Fmu *fmu, int logging) {
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", fmu->dir);
    fmu->c = fmu->api.instantiate(fmu->role, fmi2CoSimulation, fmu->guid, uri, &callbacks, 0, logging);
    if (!fmu->c) return fail(2, "%s: fmi2Instantiate returned NULL", fmu->role);
    if (!logging && fmu->api.setDebugLogging(fmu->c, 0, 0, NULL) != fmi2OK)
        return fail(3, "%s: fmi2SetDebugLogging failed", fmu->role);
    return 0;
}

#define CHECK(fmu, call)                                                                         \
    do {                                                                                         \
        fmi2Status s_ = (call);                                                                  \
        if (s_ != fmi2OK) return fail(3, "%s: %s returned status %d", (fmu)->role, #call, (int)s_); \
    } while (0)

static int set_value(Fmu *fmu, const char *name, const char *value) {
    Var *v = find(fmu, name);
    if (!v) return fail(1, "%s: no variable %s", fmu->role, name);
    if (strcmp(v->type, "Real") == 0) {
        fmi2Real x = strtod(value, NULL);
        CHECK(fmu, fmu->api.setReal(fmu->c, &v->vr, 1, &x));
    } else if (strcmp(v->type, "Integer") == 0) {
        fmi2Integer x = (fmi2Integer)strtol(value, NULL, 10);
        CHECK(fmu, fmu->api.setInteger(fmu->c, &v->vr, 1, &x));
    } else if (strcmp(v->type, "Boolean") == 0) {
        fmi2Boolean x = strcmp(value, "true") == 0 || strcmp(value, "1") == 0;
        CHECK(fmu, fmu->api.setBoolean(fmu->c, &v->vr, 1, &x));
    } else {
        return fail(1, "%s: %s has type %s, not settable here", fmu->role, name, v->type);
    }
    return 0;
}

/* ---- hostile calls: unknown references and type mismatches --------------------------- */
static fmi2ValueReference first_of_type(const Fmu *fmu, const char *type) {
    for (int i = 0; i < fmu->n_vars; i++)
        if (strcmp(fmu->vars[i].type, type) == 0) return fmu->vars[i].vr;
    return 9999;
}

static int hostile(Fmu *fmu, const char *when) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    fmi2ValueReference real = first_of_type(fmu, "Real"), boolean = first_of_type(fmu, "Boolean");
    int fatal = 0;
    for (int pass = 0; pass < 2; pass++) {
        /* pass 0: unknown reference 9999; pass 1: a reference of another type */
        fmi2ValueReference r = pass ? boolean : 9999, o = pass ? real : 9999;
        fmi2Real x = 1.5;
        fmi2Integer n = 3;
        fmi2Boolean b = 1;
        fmi2String str = "x", got_str = NULL;
        struct { const char *call; fmi2Status s; } calls[8] = {
            {"fmi2GetReal", fmu->api.getReal(fmu->c, &r, 1, &x)},
            {"fmi2SetReal", fmu->api.setReal(fmu->c, &r, 1, &x)},
            {"fmi2GetInteger", fmu->api.getInteger(fmu->c, &o, 1, &n)},
            {"fmi2SetInteger", fmu->api.setInteger(fmu->c, &o, 1, &n)},
            {"fmi2GetBoolean", fmu->api.getBoolean(fmu->c, &o, 1, &b)},
            {"fmi2SetBoolean", fmu->api.setBoolean(fmu->c, &o, 1, &b)},
            {"fmi2GetString", fmu->api.getString(fmu->c, &o, 1, &got_str)},
            {"fmi2SetString", fmu->api.setString(fmu->c, &o, 1, &str)},
        };
        for (int i = 0; i < 8; i++) {
            printf("hostile %s %s %s(vr %u) -> %s\n", fmu->role, when, calls[i].call,
                   (i < 2 ? r : o), (unsigned)calls[i].s < 6 ? names[calls[i].s] : "?");
            fatal |= calls[i].s == fmi2Fatal;
        }
    }
    fflush(stdout);
    return fatal ? fail(3, "%s: a hostile call %s returned fmi2Fatal", fmu->role, when) : 0;
}

/* ---- inputs after initialisation ----------------------------------------------------------- */
/* Terminate and free both instances, unload both libraries, free the variable tables. */
static int close_pair(Fmu *plant, Fmu *ctrl) {
    CHECK(ctrl, ctrl->api.terminate(ctrl->c));
    CHECK(plant, plant->api.terminate(plant->c));
    ctrl->api.freeInstance(ctrl->c);
    plant->api.freeInstance(plant->c);
    dlclose(ctrl->lib);
    dlclose(plant->lib);
    free(plant->vars);
    free(ctrl->vars);
    return 0;
}

static int print_inputs(Fmu *fmu) {
    for (int i = 0; i < fmu->n_vars; i++) {
        Var *v = &fmu->vars[i];
        if (strcmp(v->causality, "input") != 0 || strcmp(v->type, "Real") != 0) continue;
        fmi2Real x;
        CHECK(fmu, fmu->api.getReal(fmu->c, &v->vr, 1, &x));
        printf("input %s %s start %s value %.17g\n", fmu->role, v->name, v->start, x);
    }
    return 0;
}

/* Plant in initialisation mode: each input with a trim.<input> (not given by --set) gets it. */
static int feed_trim(Fmu *plant, const char **sets, int n_sets) {
    for (int i = 0; i < plant->n_vars; i++) {
        Var *v = &plant->vars[i];
        if (strcmp(v->causality, "input") != 0 || strcmp(v->type, "Real") != 0) continue;
        char name[300];
        snprintf(name, sizeof name, "trim.%s", v->name);
        Var *t = find(plant, name);
        if (!t || strcmp(t->causality, "calculatedParameter") != 0) continue;
        int given = 0;
        size_t len = strlen(v->name);
        for (int k = 0; k < n_sets; k++) given |= strncmp(sets[k], v->name, len) == 0 && sets[k][len] == '=';
        if (given) continue;
        fmi2Real x;
        CHECK(plant, plant->api.getReal(plant->c, &t->vr, 1, &x));
        if (x == x) CHECK(plant, plant->api.setReal(plant->c, &v->vr, 1, &x));  /* NaN: failed, reported */
    }
    return 0;
}

/* ---- the closed loop --------------------------------------------------------------------- */
int main(int argc, char **argv) {
    double h = 0.01, t_end = 2.0;
    int logging = 1, n_sets = 0, rc, hostile_calls = 0, inputs_only = 0;
    const char *csv = NULL, *sets[64], *dirs[2];
    int n_dirs = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--step") == 0 && i + 1 < argc) h = strtod(argv[++i], NULL);
        else if (strcmp(argv[i], "--t-end") == 0 && i + 1 < argc) t_end = strtod(argv[++i], NULL);
        else if (strcmp(argv[i], "--logging") == 0 && i + 1 < argc) logging = strcmp(argv[++i], "off") != 0;
        else if (strcmp(argv[i], "--hostile") == 0) hostile_calls = 1;
        else if (strcmp(argv[i], "--inputs-after-init") == 0) inputs_only = 1;
        else if (strcmp(argv[i], "--csv") == 0 && i + 1 < argc) csv = argv[++i];
        else if (strcmp(argv[i], "--set") == 0 && i + 1 < argc && n_sets < 64) sets[n_sets++] = argv[++i];
        else if (argv[i][0] != '-' && n_dirs < 2) dirs[n_dirs++] = argv[i];
        else return fail(1, "usage: fmi_host [--step H] [--t-end T] [--logging on|off] [--csv FILE] "
                            "[--set NAME=VALUE]... [--hostile] [--inputs-after-init] PLANT_DIR CONTROLLER_DIR");
    }
    if (n_dirs != 2 || !(h > 0) || !(t_end > 0)) return fail(1, "need two FMU folders, H > 0 and T > 0");

    Fmu plant = {.role = "plant"}, ctrl = {.role = "controller"};
    snprintf(plant.dir, sizeof plant.dir, "%s", dirs[0]);
    snprintf(ctrl.dir, sizeof ctrl.dir, "%s", dirs[1]);
    if ((rc = read_model_description(&plant)) || (rc = read_model_description(&ctrl))) return rc;

    /* connections by name */
    int n_in = 0, n_out = 0, n_y = 0;
    fmi2ValueReference c_in[256], c_in_src[256], c_out[256], c_out_dst[256], y_vr[512], u_start_vr[256];
    const char *y_names[512], *u_names[256];
    double u_start[256];
    for (int i = 0; i < plant.n_vars; i++)
        if (strcmp(plant.vars[i].causality, "output") == 0 && strcmp(plant.vars[i].type, "Real") == 0 && n_y < 512) {
            y_vr[n_y] = plant.vars[i].vr;
            y_names[n_y++] = plant.vars[i].name;
        }
    for (int i = 0; i < ctrl.n_vars; i++) {
        Var *v = &ctrl.vars[i], *p = find(&plant, v->name);
        if (strcmp(v->causality, "input") == 0) {
            if (!p || strcmp(p->causality, "output") != 0)
                return fail(1, "controller input %s has no plant output of that name", v->name);
            c_in[n_in] = v->vr;
            c_in_src[n_in++] = p->vr;
        } else if (strcmp(v->causality, "output") == 0) {
            if (!p || strcmp(p->causality, "input") != 0)
                return fail(1, "controller output %s has no plant input of that name", v->name);
            char u0[300];
            snprintf(u0, sizeof u0, "u0.%s", v->name);
            Var *start = find(&ctrl, u0) ? find(&ctrl, u0) : v;
            u_start[n_out] = strtod(start->start, NULL);
            u_start_vr[n_out] = p->vr;
            u_names[n_out] = v->name;
            c_out[n_out] = v->vr;
            c_out_dst[n_out++] = p->vr;
        }
    }
    Var *diverged = find(&plant, "diverged");
    printf("connected %d plant outputs -> controller inputs, %d controller outputs -> plant inputs\n",
           n_in, n_out);

    if ((rc = load(&plant)) || (rc = load(&ctrl))) return rc;
    if ((rc = instantiate(&plant, logging)) || (rc = instantiate(&ctrl, logging))) return rc;
    if (hostile_calls && ((rc = hostile(&plant, "instantiated")) || (rc = hostile(&ctrl, "instantiated"))))
        return rc;
    CHECK(&plant, plant.api.setupExperiment(plant.c, 0, 0.0, 0.0, 1, t_end));
    CHECK(&ctrl, ctrl.api.setupExperiment(ctrl.c, 0, 0.0, 0.0, 1, t_end));

    /* plant before initialisation: start at trim, parameters, the controller's u0 */
    if (!inputs_only && find(&plant, "start_at_trim") && (rc = set_value(&plant, "start_at_trim", "true")))
        return rc;
    for (int i = 0; i < n_sets; i++) {
        char name[256];
        const char *eq = strchr(sets[i], '=');
        if (!eq || (size_t)(eq - sets[i]) >= sizeof name) return fail(1, "--set %s: expected NAME=VALUE", sets[i]);
        memcpy(name, sets[i], (size_t)(eq - sets[i]));
        name[eq - sets[i]] = '\0';
        if ((rc = set_value(&plant, name, eq + 1))) return rc;
    }
    if (inputs_only) {
        CHECK(&plant, plant.api.enterInitializationMode(plant.c));
        CHECK(&plant, plant.api.exitInitializationMode(plant.c));
        CHECK(&ctrl, ctrl.api.enterInitializationMode(ctrl.c));
        CHECK(&ctrl, ctrl.api.exitInitializationMode(ctrl.c));
        if ((rc = print_inputs(&plant)) || (rc = print_inputs(&ctrl))) return rc;
        return close_pair(&plant, &ctrl);
    }
    CHECK(&plant, plant.api.setReal(plant.c, u_start_vr, (size_t)n_out, u_start));
    CHECK(&plant, plant.api.enterInitializationMode(plant.c));
    if (find(&plant, "start_at_trim") && (rc = feed_trim(&plant, sets, n_sets))) return rc;
    CHECK(&plant, plant.api.exitInitializationMode(plant.c));

    double y[512], y_in[256], u[256];
    fmi2Boolean flag = 0;
    CHECK(&plant, plant.api.getReal(plant.c, y_vr, (size_t)n_y, y));
    CHECK(&plant, plant.api.getReal(plant.c, c_in_src, (size_t)n_in, y_in));

    /* controller in initialisation: operating point y0 = the plant's initial outputs */
    CHECK(&ctrl, ctrl.api.enterInitializationMode(ctrl.c));
    fmi2ValueReference y0_vr[256];
    int n_y0 = 0;
    for (int i = 0; i < ctrl.n_vars; i++)
        if (strcmp(ctrl.vars[i].causality, "input") == 0) {
            char y0[300];
            snprintf(y0, sizeof y0, "y0.%s", ctrl.vars[i].name);
            Var *p = find(&ctrl, y0);
            if (p) y0_vr[n_y0++] = p->vr;
        }
    if (n_y0 == n_in) CHECK(&ctrl, ctrl.api.setReal(ctrl.c, y0_vr, (size_t)n_in, y_in));
    CHECK(&ctrl, ctrl.api.setReal(ctrl.c, c_in, (size_t)n_in, y_in));
    CHECK(&ctrl, ctrl.api.exitInitializationMode(ctrl.c));
    CHECK(&ctrl, ctrl.api.getReal(ctrl.c, c_out, (size_t)n_out, u));
    CHECK(&plant, plant.api.setReal(plant.c, c_out_dst, (size_t)n_out, u));
    if (diverged) CHECK(&plant, plant.api.getBoolean(plant.c, &diverged->vr, 1, &flag));
    if (hostile_calls && ((rc = hostile(&plant, "initialised")) || (rc = hostile(&ctrl, "initialised"))))
        return rc;

    FILE *out = csv ? fopen(csv, "w") : NULL;
    if (csv && !out) return fail(1, "cannot write %s", csv);
    if (out) {
        fputs("time", out);
        for (int i = 0; i < n_y; i++) fprintf(out, ",%s", y_names[i]);
        for (int i = 0; i < n_out; i++) fprintf(out, ",%s", u_names[i]);
        fputs(diverged ? ",diverged\n" : "\n", out);
    }
    long n_steps = (long)(t_end / h + 0.5);
    for (long k = 0; k <= n_steps; k++) {
        if (k > 0) {                                  /* Gauss-Seidel, plant first */
            double t0 = (double)(k - 1) * h;
            CHECK(&plant, plant.api.doStep(plant.c, t0, h, 1));
            CHECK(&plant, plant.api.getReal(plant.c, y_vr, (size_t)n_y, y));
            CHECK(&plant, plant.api.getReal(plant.c, c_in_src, (size_t)n_in, y_in));
            if (diverged) CHECK(&plant, plant.api.getBoolean(plant.c, &diverged->vr, 1, &flag));
            CHECK(&ctrl, ctrl.api.setReal(ctrl.c, c_in, (size_t)n_in, y_in));
            CHECK(&ctrl, ctrl.api.doStep(ctrl.c, t0, h, 1));
            CHECK(&ctrl, ctrl.api.getReal(ctrl.c, c_out, (size_t)n_out, u));
            CHECK(&plant, plant.api.setReal(plant.c, c_out_dst, (size_t)n_out, u));
        }
        if (out) {
            fprintf(out, "%.17g", (double)k * h);
            for (int i = 0; i < n_y; i++) fprintf(out, ",%.17g", y[i]);
            for (int i = 0; i < n_out; i++) fprintf(out, ",%.17g", u[i]);
            if (diverged) fprintf(out, ",%d", flag ? 1 : 0);
            fputc('\n', out);
        }
        if (flag) return fail(3, "the plant reports diverged = true at t = %g s", (double)k * h);
    }
    if (out) fclose(out);
    if ((rc = close_pair(&plant, &ctrl))) return rc;
    printf("closed loop done: %ld steps of %g s, both instances freed\n", n_steps, h);
    return 0;
}
