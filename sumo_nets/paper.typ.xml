<?xml version="1.0" encoding="UTF-8"?>
<!-- Speed 45 m/s: the highest ego speed a run may ask for (schema), so no speed
     limit caps SUMO's vehicles below the scenario's speeds. -->
<types>
    <type id="freeway_2_shoulder" numLanes="3" speed="45.0" priority="13"/>
</types>
