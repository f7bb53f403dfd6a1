<?xml version="1.0" encoding="UTF-8"?>

<!-- built from sumo_nets/paper.* by espp_traffic.sim.network.build_network -->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,4000.00,0.00" origBoundary="0.00,0.00,4000.00,0.00" projParameter="!"/>

    <type id="freeway_2_shoulder" priority="13" numLanes="3" speed="45.00"/>

    <edge id="road" from="start" to="end" priority="13" type="freeway_2_shoulder">
        <lane id="road_0" index="0" allow="emergency authority" speed="45.00" length="4000.00" width="3.50" shape="0.00,-9.75 4000.00,-9.75"/>
        <lane id="road_1" index="1" speed="45.00" length="4000.00" width="4.00" shape="0.00,-6.00 4000.00,-6.00"/>
        <lane id="road_2" index="2" speed="45.00" length="4000.00" width="4.00" shape="0.00,-2.00 4000.00,-2.00"/>
    </edge>

    <junction id="end" type="dead_end" x="4000.00" y="0.00" incLanes="road_0 road_1 road_2" intLanes="" shape="4000.00,-11.50 4000.00,0.00"/>
    <junction id="start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-11.50"/>

</net>
