"""The project's errors: one base, specific subclasses of ValueError where they fit."""


class GazeError(Exception):
    """Base of every error raised on purpose by the gaze head packages."""


class ParameterValueError(GazeError, ValueError):
    """A parameter value outside its type or range; the message names the field and the range."""


class InvalidMessage(GazeError, ValueError):
    """A message that breaks the wire contract; the message names the field and the allowed range."""


class InvalidName(GazeError, ValueError):
    """A namespace or topic name that ROS does not allow; the message says what is allowed."""
