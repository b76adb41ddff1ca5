within TwoMassDrive.Examples;
model ReversalsAndLoadSteps "Speed reversals of +/-1 pu with load-torque steps, 12 s"
  parameter Types.TimeConstant T2(min = 1e-6) = 0.203 "True load-side time constant";
  Drive drive(T2 = T2) "Closed-loop drive";
equation
  drive.wRef = if time < 0.1 then 0 elseif time < 3 then 1 elseif time < 6 then -1
    elseif time < 9 then 1 elseif time < 11 then -1 else 0;
  drive.mL = if time < 1.5 then 0 elseif time < 4.5 then 0.5 elseif time < 7.5 then -0.5
    elseif time < 10.5 then 1 else 0;
  annotation (
    experiment(StartTime = 0, StopTime = 12, Interval = 0.005),
    Documentation(info = "<html>
<p>Speed reference: 0, then +1 pu at 0.1 s, reversed every 3 s (-1, +1, -1 pu) and back to 0
at 11 s. Load torque: 0.5 pu from 1.5 s, -0.5 pu from 4.5 s, 1 pu from 7.5 s, off at
10.5 s. The reversals saturate the torque at +/-meMax and exercise the anti-windup; the load
steps excite the shaft. The true T2 is a parameter of the example.</p>
</html>"));
end ReversalsAndLoadSteps;
