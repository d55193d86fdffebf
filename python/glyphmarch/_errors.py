"""The exceptions and warnings glyphmarch raises (the extension module raises these classes)."""


class Error(Exception):
    """Base class of every error glyphmarch raises; the message is the engine's."""


class InputError(Error, ValueError):
    """A bad argument or bad data: a wrong shape, a non-finite affine, an unknown method or
    option value, an out-of-range number. A ``ValueError``."""


class FileError(Error, OSError):
    """A file that could not be read or written (a scene file, the bench's output folder).
    An ``OSError``."""


class DeviceError(Error, RuntimeError):
    """The Vulkan device, driver or environment failed: no loader or device, out of device
    memory, a device lost, errors reported by the validation layer
    (``GLYPHMARCH_VALIDATION=1``). A ``RuntimeError``."""


class DataWarning(UserWarning):
    """A doubt about the data worth telling (a tensor component order that looks wrong),
    the warnings ``glyphmarch render`` prints on stderr."""
