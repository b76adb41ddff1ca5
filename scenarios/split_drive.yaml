# The drive of test 1 as two FMUs on the bus: the pole-placement controller
# (fmus/TwoMassController.fmu) sampled every 5 ms and the two-mass plant
# (fmus/TwoMassPlant.fmu), the shape of a controller FMU coupled with a vendor's plant FMU.
# Order [plant, controller]: the plant's states at t_k go to the controller, whose torque
# of t_k drives the plant over [t_k, t_k+1].
name: split_drive
description: "Test 1 with the controller and the plant as separate FMUs"
T2N: 0.203
step: 0.005
duration: 12.0
plant:
  fmu: ../fmus/TwoMassPlant.fmu
  parameters: {T2: 2 T2N}
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms}
components:
  - name: controller
    fmu: ../fmus/TwoMassController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: w2, ms: ms}
    outputs: {me: me}
order: [plant, controller]
signals:
  speed_reference: {type: reversal, amplitude: 1.0, period: 3.0, start: 0.05, ramp_time: 1.0}
  load_torque: {type: steps, steps: [[1.0, 0.5], [4.0, 0.8], [7.0, 0.3], [10.0, 0.6]]}
noise:
  seed: 1
  std: {w1: 0.002}
estimators:
  - name: MNEKF
    type: MNEKF
    initial_T2: [6.5 T2N, 0.5 T2N]
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
outputs:
  formats: [csv]
  figures: true
