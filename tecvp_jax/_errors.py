"""The one base of every refusal this package raises (``TecvpError``)."""


class TecvpError(Exception):
    """A refusal of the user's input, files or environment.

    Its message is one line that names the field, option or file and says what is allowed. ``cli.main`` prints
    it as ``tecvp: error: MESSAGE`` and exits with status 2; a Python caller catches ``TecvpError`` (or the
    subclass, which also keeps its historical base, ``ValueError`` or ``RuntimeError``).
    """
