# The default study with assistance: 30 % of the walking ankle plantarflexor moment in push-off and
# 20 % of the hip flexor moment around toe-off, 20 % of the running ankle plantarflexor moment in
# stance (the running moments are a per-kg template, see docs/pneumatics.md); every asked sample
# within the 6 bar maximum, each wearer getting at least 95 % of the asked moment; minimise the peak
# muscle velocities and the air per stride.
format: exodesign-study/1
name: assisted
description: >
  The default study's design space, population, margins, fit draws and held-out wearers, with
  assistance: 30 % of the ankle plantarflexor and 20 % of the hip flexor moment in walking, 20 % of
  the ankle plantarflexor moment in running; every asked sample within the 6 bar maximum, each
  wearer getting at least 95 % of the asked moment; minimise the peak muscle velocity in walking
  and in running and the free air per stride.
population:
  name: default            # 53 walking adults (WBDS + Lencioni), 45 runners (Fukuchi)
  adults_only: true
gaits:
  walking: {}
  running: {}
design_space:
  base: paper
  variables:
    - muscles: all
      points: [origin, insertion, via]
      coordinates: [along, offset]
      delta_m: [-0.04, 0.04]
  symmetry: none
  min_abs_offset_m: 0.02
  tendon: standing
  rest_length_m: [0.05, 0.60]
  tendon_length_m: [0.05, 0.40]   # two end fittings (docs/optimize.md, Tendons)
  sizes: {all: [20mm]}
limits:
  min_moment_arm_m: 0.002
requirements:   # assistance, N·m per kg of body mass, over the phase window (% of the cycle)
  - {action: ankle_plantar_flexion, gait: walking, phase_percent: [40, 60], torque_nm_per_kg: 0.10}
  - {action: hip_flexion, gait: walking, phase_percent: [55, 75], torque_nm_per_kg: 0.05}
  - {action: knee_extension, gait: walking, phase_percent: [0, 15], torque_nm_per_kg: 0.05}
assistance:     # shares of the biological (inverse-dynamics) moment over phase windows (% of the cycle)
  windows:
    - {action: ankle_plantar_flexion, gait: walking, fraction: 0.30, phase_percent: [40, 62]}
    - {action: hip_flexion, gait: walking, fraction: 0.20, phase_percent: [50, 75]}
    - {action: ankle_plantar_flexion, gait: running, fraction: 0.20, phase_percent: [5, 35]}
  min_pressure_bar: 0.2      # the opposing muscle's pre-pressure
  supply_pressure_bar: 7.0   # regulated supply
  valve_critical_ratio: 0.3  # ISO 6358-1 b
  max_pressure: true         # assist.pressure: every asked sample within the size's maximum
  min_reached: 0.95          # assist.reached: each wearer gets >= 95 % of the asked moment
  bottle_volume_l: 1.1       # report: a 1.1 l bottle at 200 bar
  bottle_pressure_bar: 200
objectives: [walking_velocity, running_velocity, air_per_stride]
optimizer:
  algorithm: nsga2
  population_size: 100
  trials: 5000
  seed: 1
  polish: recommended     # scipy COBYLA on the knee-point design after the search
margins:        # sized this far inside the McKibben limits [percentage points]; torque requirements × 1.25
  contraction_points: 3.0
  stretch_points: 2.5
  torque_safety_factor: 1.25
robustness:     # every wearer keeps every limit in >= 95 % of 64 scrambled-Sobol fit draws
  draws: 64
  attachment_mm: 10       # each attachment point off by up to ±10 mm along and across its segment
  attachment_mode: per_point
  pelvic_tilt_deg: 3
  segment_scale_sd: 0.03  # thigh and shank length SD around 0.245 H / 0.246 H (WBDS measured leg lengths)
  tendon: refit           # tendons set standing on the wearer as fitted
  share: 0.95
holdout:        # 20 % of each dataset's wearers, stratified by height, never seen by the search
  share: 0.2
