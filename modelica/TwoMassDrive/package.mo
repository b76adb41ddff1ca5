within;
package TwoMassDrive "Per-unit two-mass (elastic shaft) electric drive with a state speed controller"
  annotation (
    version = "0.1.0",
    Documentation(info = "<html>
<p>A two-mass drive: a motor and a working machine coupled by an elastic shaft whose inertia is
split between the two sides, in per-unit quantities. The package holds</p>
<ul>
<li><a href=\"modelica://TwoMassDrive.Plant\">Plant</a>: the mechanical system alone,</li>
<li><a href=\"modelica://TwoMassDrive.StateController\">StateController</a>: a PI speed
controller on the load speed with shaft-torque and speed-difference feedbacks, tuned by pole
placement,</li>
<li><a href=\"modelica://TwoMassDrive.Drive\">Drive</a>: the closed loop, the model exported as
<code>fmus/TwoMassDrive.fmu</code>,</li>
<li><a href=\"modelica://TwoMassDrive.Examples\">Examples</a>: the drive with time-function
references, simulated without external inputs.</li>
</ul>
<p>Per-unit base: speeds are relative to the nominal speed, torques to the nominal torque. The
mechanical time constants are T = J&middot;&Omega;<sub>N</sub>/M<sub>N</sub> (inertias) and
T<sub>c</sub> = M<sub>N</sub>/(c&middot;&Omega;<sub>N</sub>) (shaft stiffness c). The nominal
values T1 = T2N = 0.203 s are those of the laboratory bench of Wr&oacute;bel, &#346;leszycki and
Majda&#324;ski (Energies 2026, 19, 28). That article does not state Tc; Tc = 0.0026 s is an
assumption taken from earlier benches of the same laboratory, giving a shaft resonance near
61.6 rad/s at T2 = T2N.</p>
<p>The package depends on no other library (not even the Modelica Standard Library).</p>
</html>"));
end TwoMassDrive;
