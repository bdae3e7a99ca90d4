"""The base layer: what every other part of the project builds on, importing nothing of the project.

* :mod:`~aeroelastic_control.core.errors`: the package's exceptions (ConfigError, DataError, ...).
* :mod:`~aeroelastic_control.core.validation`: checks of user options that name the offending key.
* :mod:`~aeroelastic_control.core.paths`: where the package's data (``config/``) lives.
* :mod:`~aeroelastic_control.core.timebase`: simulation time in integer nanoseconds, the step clock.
* :mod:`~aeroelastic_control.core.run_status`: how a run ended, exit codes, strict JSON.
* :mod:`~aeroelastic_control.core.controller`: the controller protocol and its base class.
* :mod:`~aeroelastic_control.core.actuator`: flap limits, the actuator, the one saturation/rate-limit rule.
* :mod:`~aeroelastic_control.core.safe_yaml`: safe, bounded YAML for user input.
* :mod:`~aeroelastic_control.core.contract`: the ROS topic contract as data (names, QoS, keys, decoders).
* :mod:`~aeroelastic_control.core.registry`: the controller types, where each one's module and node live.

Nothing here imports ROS, and nothing imports the plant, the numeric packages or the top layer;
``test/test_layering.py`` checks it.
"""
