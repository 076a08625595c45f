"""Files and identities: gains files (``gains_io``, start here) and their ROS 2, JSON and YAML exports
(``gains_export``), resumable sweep chunks (``chunk_store``),
tuning checkpoints (``checkpoint``), ``tecvp identify``'s identified.json (``identified_io``), atomic files (``atomic``), output folders that replace only what this
package wrote (``outputs``), provenance records
(``provenance``), traced programs cached across runs (``program_cache``) and the source digest and library
versions both key on (``fingerprint``).

May import ``model``, ``control`` and ``sim``."""
