within;
package SIDrive "A two-inertia drive train in SI units, as another vendor might model it"
  model TwoInertias "Motor and load inertias coupled by a torsional spring, in SI units"
    parameter Real J1(unit = "kg.m2", min = 1e-9) = 0.004413 "Inertia of the motor side";
    parameter Real J2(unit = "kg.m2", min = 1e-9) = 0.008826 "Inertia of the load side";
    parameter Real c(unit = "N.m/rad", min = 1e-9) = 8.3612 "Torsional stiffness of the shaft";
    input Real tauMotor(unit = "N.m") "Electromagnetic torque of the motor";
    input Real tauLoad(unit = "N.m") "Load torque";
    output Real omegaMotor(unit = "rad/s", start = 0, fixed = true) "Motor speed";
    output Real omegaLoad(unit = "rad/s", start = 0, fixed = true) "Load speed";
    output Real tauShaft(unit = "N.m", start = 0, fixed = true) "Torque in the shaft";
  equation
    J1*der(omegaMotor) = tauMotor - tauShaft;
    J2*der(omegaLoad) = tauShaft - tauLoad;
    der(tauShaft) = c*(omegaMotor - omegaLoad);
    annotation (
      experiment(StartTime = 0, StopTime = 8, Interval = 0.005),
      Documentation(info = "<html>
<p>The same physics as <a href=\"modelica://TwoMassDrive.Plant\">TwoMassDrive.Plant</a>, written
in SI units and parametrised by inertias and a stiffness instead of per-unit time constants:</p>
<pre>
  J1 &middot; d&omega;1/dt = &tau;motor - &tau;shaft
  J2 &middot; d&omega;2/dt = &tau;shaft - &tau;load
  d&tau;shaft/dt = c &middot; (&omega;1 - &omega;2)
</pre>
<p>With the drive's base (rated speed &omega;N in rad/s, rated torque MN in N&middot;m) its
per-unit time constants are T1 = J1&middot;&omega;N/MN, T2 = J2&middot;&omega;N/MN and
Tc = MN/(c&middot;&omega;N). The defaults are those of the per-unit plant (T1 = 0.203 s,
T2 = 0.406 s, Tc = 0.0026 s) for &omega;N = 151.8 rad/s and MN = 3.3 N&middot;m. The FMU
built from it, <code>fmus/SITwoInertias.fmu</code>, stands in for a vendor's plant in
<code>scenarios/vendor_si.yaml</code>.</p>
</html>"));
  end TwoInertias;
  annotation (Documentation(info = "<html>
<p>A plant from another route than the per-unit package TwoMassDrive, for swapping a vendor's
FMU into the project's co-simulation: SI units, inertias and a stiffness.</p>
</html>"));
end SIDrive;
