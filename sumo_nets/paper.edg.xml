<?xml version="1.0" encoding="UTF-8"?>
<!-- Lane 0 is the hard shoulder (the paper's emergency stopping lane), closed to
     normal traffic; lanes 1 and 2 are the paper's two 4 m travel lanes.
     spreadType "right": the lanes lie to the right of the node line. -->
<edges>
    <edge id="road" from="start" to="end" type="freeway_2_shoulder" spreadType="right">
        <lane index="0" width="3.5" allow="emergency authority"/>
        <lane index="1" width="4.0"/>
        <lane index="2" width="4.0"/>
    </edge>
</edges>
