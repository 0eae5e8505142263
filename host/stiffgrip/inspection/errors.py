"""The inspection's one error: a one-line message saying what happened and what to do."""


class InspectionError(ValueError):
    """A run, a reference or a request that cannot be used (the message says why)."""


class ReferenceRefused(InspectionError):
    """`learn_reference` would not learn from these parts (too few, disagreeing, mixed)."""
