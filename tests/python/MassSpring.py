# A plant model written the way users of PythonFMU write theirs: a mass on a spring with
# damping, driven by a force. `pythonfmu build -f MassSpring.py` makes it an FMI 2.0
# co-simulation FMU that no code of this project wrote the exporter of.
from pythonfmu import Fmi2Causality, Fmi2Variability, Fmi2Slave, Real


class MassSpring(Fmi2Slave):
    author = "hil tests"
    description = "A mass on a spring with damping, driven by a force"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass_kg = 2.0
        self.stiffness_n_m = 50.0
        self.damping_n_s_m = 1.5
        self.force_n = 0.0
        self.position_m = 0.0
        self.velocity_m_s = 0.0
        # A model that gives up (its step returns false) from this time on: how a user's
        # model that leaves its valid range fails.
        self.fail_after_s = 1e9
        self.register_variable(Real("fail_after_s", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("mass_kg", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("stiffness_n_m", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("damping_n_s_m", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("force_n", causality=Fmi2Causality.input))
        self.register_variable(Real("position_m", causality=Fmi2Causality.output))
        self.register_variable(Real("velocity_m_s", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_after_s:
            return False
        a = (self.force_n - self.stiffness_n_m * self.position_m - self.damping_n_s_m * self.velocity_m_s) / self.mass_kg
        self.velocity_m_s += a * step_size
        self.position_m += self.velocity_m_s * step_size
        return True
