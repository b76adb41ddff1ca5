within TwoMassDrive.Examples;
model PlantTorqueSteps "Open-loop plant driven by torque steps"
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203 "Load-side time constant";
  Plant plant(T2 = T2) "Two-mass system";
equation
  plant.me = if time < 0.1 then 0 elseif time < 0.6 then 1 elseif time < 1.1 then -1 else 0;
  plant.mL = if time < 0.35 then 0 elseif time < 0.85 then 0.5 else 0;
  annotation (
    experiment(StartTime = 0, StopTime = 2, Interval = 0.005),
    Documentation(info = "<html>
<p>The plant without a controller: electromagnetic torque pulses of +/-1 pu and a load-torque
pulse, which excite the undamped shaft oscillation.</p>
</html>"));
end PlantTorqueSteps;
