"""Speed and cost: ``tecvp bench`` (``bench``, start here), its NumPy peer (``peer``), operation counts from
jaxprs beside the paper's Tables 1-2 (``opcount``) and controller-only timing (``controller_cost``).

May import every layer below it (through ``tuning``)."""
