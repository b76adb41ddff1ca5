# Identify the load time constant T2 of a two-mass drive: the template to start from.
# The filter settings are left to the defaults, which are for identification (exact
# zero-order-hold model, R from the declared measurement noise, Q and P0 as documented in
# estimators.FilterConfig); change them only with a reason.
#
# What to change for your own drive:
#  - plant: your plant FMU and how its variables map to the bus (per unit: speeds in units
#    of the rated speed, torques in units of the rated torque, time constants in s). Here:
#    our two-mass plant with our state controller sampled every 5 ms, as a digital drive runs.
#  - T2N, and the plant's T1 and Tc with the same values in `filter:` (T1, Tc) when they differ
#    from 0.203 s and 0.0026 s: the filters know the motor and the shaft, they identify the load.
#  - noise.std.w1: the noise of your speed measurement (pu); R follows from it.
#  - estimators: the initial T2 of the members should span the loads you expect.
#  - signals: a reference with speed changes (T2 is seen only while the drive accelerates).
# To identify from a recorded log instead, start from identify_recording.yaml.
name: identify
description: "Identification of T2 with the default filter settings on our sampled drive"
T2N: 0.203
step: 0.005
duration: 8.0
plant:
  fmu: ../fmus/TwoMassPlant.fmu
  parameters: {T2: 3 T2N}        # the truth this template is scored against
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms}
components:
  - name: controller
    fmu: ../fmus/TwoMassController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: w2, ms: ms}
    outputs: {me: me}
order: [plant, controller]
signals:
  speed_reference: {type: reversal, amplitude: 1.0, period: 3.0, start: 0.05, ramp_time: 0.5}
  load_torque: {type: steps, steps: [[1.0, 0.4], [3.5, 0.7], [6.0, 0.2]]}
noise:
  seed: 7
  std: {w1: 0.001}
estimators:
  - name: MNEKF
    type: MNEKF
    initial_T2: [6.5 T2N, 2 T2N, 0.5 T2N]   # span the loads you expect
    # identify: [T2, Tc]      # the shaft's Tc too, where it is not known to a few percent (what
    #                         # each costs in T2's error: docs, "Identifying your drive")
    # identify: [T1, T2, Tc]  # the motor's T1 too, where the datasheet leaves out the coupling
outputs:
  formats: [csv]
  figures: true
