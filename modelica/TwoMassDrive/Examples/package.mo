within TwoMassDrive;
package Examples "Drive simulations with time-function references, runnable without external inputs"
  annotation (Documentation(info = "<html>
<p>Models that wrap <a href=\"modelica://TwoMassDrive.Drive\">Drive</a> or
<a href=\"modelica://TwoMassDrive.Plant\">Plant</a> with references defined as functions of
time, so that any Modelica tool simulates them as they stand. All switching instants are
multiples of 5 ms: a co-simulation master stepping the FMU at 5 ms with the same signals held
over each step then feeds the FMU exactly the signal the Modelica model sees, which is how the
project checks its FMU against a Modelica compiler.</p>
</html>"));
end Examples;
