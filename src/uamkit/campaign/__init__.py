"""How often it works: task families, ``[vary]`` tables and Monte-Carlo campaigns on Dask.

``uamkit campaign SPEC --out DIR`` (see :mod:`uamkit.campaign.spec`) runs a campaign's trials
(:mod:`uamkit.campaign.trial`) in this process or on Dask (:mod:`uamkit.campaign.run`), keeps one
record per trial (:mod:`uamkit.campaign.store`) and reports rates with Wilson intervals
(:mod:`uamkit.campaign.stats`, :mod:`uamkit.campaign.report`).
"""
