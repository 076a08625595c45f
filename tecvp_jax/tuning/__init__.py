"""Search over gains: the config schema (``config``, start here), gain spaces and samplers (``gain_space``),
the objective and ranking (``objective``), chunked batch evaluation (``evaluate``) and the ``sweep``,
``tune`` and ``compare`` jobs.

May import every layer below it: ``model``, ``control``, ``sim``, ``store`` and ``report``."""
