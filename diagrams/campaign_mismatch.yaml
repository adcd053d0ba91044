# A robustness campaign around case A (PFL-C, true state): load mass, platform mass and
# inertia, steady wind of random speed and direction, and perturbed initial angles.
#   drake-pfl campaign diagrams/campaign_mismatch.yaml [--workers 2] [--scheduler tcp://...]
base: case_a.yaml
runs: 40
seed: 0
duration: 20.0
perturbations:
  load_mass: {distribution: log_uniform, low: 0.7, high: 28.0}
  platform_mass: {distribution: uniform, low: 3.0, high: 10.0}
  platform_inertia_scale: {distribution: log_uniform, low: 0.5, high: 10.0}
  wind_speed: {distribution: uniform, low: 0.0, high: 8.0}
  wind_direction_deg: {distribution: uniform, low: -180.0, high: 180.0}
  initial_q_std: 0.1
max_final_abs_q: 0.01
worst_cases: 3
