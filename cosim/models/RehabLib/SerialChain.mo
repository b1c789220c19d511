within RehabLib;
model SerialChain "Serial chain of n revolute joints (standard DH), recursive Newton-Euler dynamics, free tip"
  extends SerialChainBase;
equation
  for k in 1:3 loop
    fc[n, k] = 0;
    nc[n, k] = 0;
  end for;
  annotation(Documentation(info="<html>
<p>SerialChainBase with nothing attached to the last link.</p>
</html>"));
end SerialChain;
