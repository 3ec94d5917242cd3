"""Error types for user mistakes. The CLI turns each into one line and exit code 2."""


class GeoauvError(Exception):
    """Base of every mistake a user can make (bad file, bad value, infeasible request)."""


class VehicleFileError(GeoauvError):
    """A vehicle file is missing, malformed, or has a field with a wrong value."""


class InputError(GeoauvError):
    """A value given on the command line or to the API is malformed or out of range."""


class MissionFileError(GeoauvError):
    """A mission file is missing, malformed, or has a field with a wrong value."""


class PlanError(GeoauvError):
    """A plan cannot be flown: a field is not decoupling, a motion is not realizable, or the
    thrusters would saturate. The message names the segment and what to change."""


class DataFileError(GeoauvError):
    """An experiment or component file (identification) is missing or malformed."""
