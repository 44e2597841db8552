# Adjustable tendons: every wearer's tendons set in the standing pose (as the default study).
format: exodesign-study/1
name: adjustable_tendon
description: 'Adjustable tendons: every wearer''s tendons set in the standing pose (as the default study).'
population:
  name: default
  adults_only: true
gaits:
  walking: {}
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
  gait: walking
  phase_percent:
  - 40
  - 60
  torque_nm_per_kg: 0.1
- action: hip_flexion
  gait: walking
  phase_percent:
  - 55
  - 75
  torque_nm_per_kg: 0.05
- action: knee_extension
  gait: walking
  phase_percent:
  - 0
  - 15
  torque_nm_per_kg: 0.05
objectives:
- walking_velocity
- running_velocity
- volume
optimizer:
  algorithm: nsga2
  population_size: 100
  trials: 5000
  seed: 1
