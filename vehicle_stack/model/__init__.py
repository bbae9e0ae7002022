"""The paper's vehicle model: parameters, longitudinal forces and energy (Eq. 7)."""
