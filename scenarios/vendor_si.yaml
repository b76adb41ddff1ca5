# A vendor's plant in SI units in place of ours: fmus/SITwoInertias.fmu (modelica/SIDrive, built
# by our exporter: inertias in kg·m², a stiffness in N·m/rad, speeds in rad/s, torques in N·m),
# closed by our per-unit state controller FMU, the MNEKF identifying the load inertia.
#  - plant.base: the drive's 1 pu, rated speed 151.8 rad/s (1450 rpm) and rated torque 3.3 N·m.
#    Every mapped speed and torque is converted from the FMU's declared unit (no scales here).
#  - plant.mechanics: which FMU parameters are the motor inertia (T1), the load inertia (T2, the
#    truth) and the shaft stiffness (Tc); T = J w_N / M_N, Tc = M_N / (c w_N).
#  - the controller and the filters take T1 and Tc from the plant (T1: plant, Tc: plant); the run
#    warns when a filter's T1 or Tc is more than 5 % from the plant's.
#  - the identified T2 is also reported as the load inertia in kg·m² (summary, run.json).
# What to change for your own FMU: the file, base, mechanics and the variable names.
name: vendor_si
description: "Identification of the load inertia of an SI-unit plant FMU under our controller"
T2N: 0.203
step: 0.005
duration: 8.0
plant:
  fmu: ../fmus/SITwoInertias.fmu
  base: {speed: 151.8, torque: 3.3}
  mechanics: {T1: J1, T2: J2, Tc: c}
  parameters: {J2: 0.0199}
  inputs: {tauMotor: me, tauLoad: load_torque}
  outputs: {w1: omegaMotor, w2: omegaLoad, ms: tauShaft}
components:
  - name: controller
    fmu: ../fmus/TwoMassController.fmu
    parameters: {T1: plant, Tc: plant}  # designed for the plant's motor and shaft (and for T2N)
    inputs: {wRef: speed_reference, w1: w1, w2: w2, ms: ms}
    outputs: {me: me}
order: [plant, controller]
signals:
  # ramps of 0.5 s, as identify.yaml: brisk enough that the data rule out a shaft 25 % off (the shaft check)
  speed_reference: {type: reversal, amplitude: 1.0, period: 3.0, start: 0.05, ramp_time: 0.5}
  load_torque: {type: steps, steps: [[1.0, 0.5], [4.0, 0.8], [7.0, 0.3]]}
noise:
  seed: 1
  std: {w1: 0.001}
estimators:
  - name: MNEKF
    type: MNEKF
    initial_T2: [6.5 T2N, 2 T2N, 0.5 T2N]
    filter: {T1: plant, Tc: plant}
outputs:
  formats: [csv]
  figures: true
