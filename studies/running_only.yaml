# Running only: the default study without walking; ankle push-off assistance in running stance.
format: exodesign-study/1
name: running_only
description: 'Running only: the default study without walking; ankle push-off assistance in running stance.'
population:
  name: default
  adults_only: true
gaits:
  running: {}
design_space:
  base: paper
  variables:
  - muscles: all
    points:
    - origin
    - insertion
    - via
    coordinates:
    - along
    - offset
    delta_m:
    - -0.04
    - 0.04
  symmetry: none
  min_abs_offset_m: 0.02
  tendon: standing
  rest_length_m:
  - 0.05
  - 0.6
  tendon_length_m:
  - 0.05
  - 0.4
  sizes:
    all:
    - 20mm
limits:
  min_moment_arm_m: 0.002
requirements:
- action: ankle_plantar_flexion
  gait: running
  phase_percent:
  - 15
  - 40
  torque_nm_per_kg: 0.1
objectives:
- running_velocity
- volume
optimizer:
  algorithm: nsga2
  population_size: 100
  trials: 5000
  seed: 1
