<?xml version="1.0" encoding="UTF-8"?>
<!-- The paper's road: straight, 4 km, along +x. -->
<nodes>
    <node id="start" x="0.0" y="0.0" type="priority"/>
    <node id="end" x="4000.0" y="0.0" type="priority"/>
</nodes>
