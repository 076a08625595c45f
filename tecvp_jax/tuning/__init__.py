"""Search over gains: the config schema (``config``, start here: plain frozen data), a config resolved against
the files it names, the value every job runs (``experiment``), the embedded configs of commands run
without one (``defaults``), gain spaces and samplers (``gain_space``), the objective terms and statuses
(``objective``), scenario aggregation, CVaR, success rates and risk ranking (``risk``), chunked batch
evaluation (``evaluate``) and where its chunks run: this process or a Ray cluster (``executor``), scoring
and ranking evaluated gain sets, shared by the jobs (``scoring``), the tuners as pure state machines
(``tuners``), successive halving over draws (``halving``), failing draws by index and the perturbations of a
replay (``replay``), and the ``sweep``, ``tune``, ``compare`` and ``robustness`` jobs, and the report.html of
each (``html_reports``). ``tune`` is split by role: the loop (``tune``), its state and checkpoint
(``tune_checkpoint``), the choice of the exported set and its test verdict (``selection``), the dominant
failure of each scenario the verdict finds below the bound (``failures``) and report.md (``tune_report``).

May import every layer below it: ``model``, ``control``, ``sim``, ``store`` and ``report``."""
