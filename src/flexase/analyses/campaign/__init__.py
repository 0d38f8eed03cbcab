"""Gust-load campaigns on Dask: sweeps over payload, airspeed and gusts, resumable and
fault-tolerant, with loads envelopes and the paper's Fig. 19 map (``flexase campaign``).

* :mod:`~flexase.analyses.campaign.spec` -- the TOML spec file and its grid;
* :mod:`~flexase.analyses.campaign.gust_tables` -- its ``[[grid.gust]]`` tables by kind
  (DARPA, 1-cos, tuned 1-cos, von Karman) and the ``[search]`` table;
* :mod:`~flexase.analyses.campaign.case_data` -- a case's parameters, settings, result and
  the measures both routes share;
* :mod:`~flexase.analyses.campaign.worker` -- what a worker process keeps between cases
  (stored files, trimmed plants);
* :mod:`~flexase.analyses.campaign.case` -- one case as a worker runs it (in-process route);
* :mod:`~flexase.analyses.campaign.fmu_route` -- one case through the built FMUs (fmpy);
* :mod:`~flexase.analyses.campaign.preparation` -- the controller design and FMU build a
  worker does once per campaign;
* :mod:`~flexase.analyses.campaign.results` -- ``results.csv`` (damaged lines moved aside);
* :mod:`~flexase.analyses.campaign.parquet` -- ``results.parquet`` (pyarrow, optional);
* :mod:`~flexase.analyses.campaign.search` -- the worst-case H search on the engine;
* :mod:`~flexase.analyses.campaign.folder` -- the folder's lock and the files it owns;
* :mod:`~flexase.analyses.campaign.cluster` -- bounded connects and waits, cluster faults;
* :mod:`~flexase.analyses.campaign.engine` -- the Dask run: submission, resume, failures.
"""

from flexase.analyses.campaign.case import run_case
from flexase.analyses.campaign.case_data import CaseParameters, CaseResult, CaseSettings
from flexase.analyses.campaign.engine import CampaignReport, run_campaign, start_client
from flexase.analyses.campaign.spec import CampaignSpec, case_id, load_spec, spec_from_dict

__all__ = ["CampaignReport", "CampaignSpec", "CaseParameters", "CaseResult", "CaseSettings", "case_id",
           "load_spec", "run_campaign", "run_case", "spec_from_dict", "start_client"]
