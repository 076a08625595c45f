"""Speed and cost: ``tecvp bench`` (``bench``, start here), its NumPy peer (``peer``), operation counts from
jaxprs beside the paper's Tables 1-2 (``opcount``), controller-only timing (``controller_cost``) and the
bench's rows on a two-node Ray cluster in a loopback-only namespace (``cluster_bench``).

May import every layer below it (through ``tuning``)."""
