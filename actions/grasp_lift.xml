<?xml version="1.0" encoding="UTF-8"?>
<!-- Grasp and lift: the paper's Table II, its typos corrected and made
     exact (the object, the table and the trajectories it leaves out "for
     brevity"). The same file runs on every platform. -->
<statemachine name="grasp_and_lift">
  <object name="bottle">
    <pose><position>0.45 0.00 0.08</position><orientation>0 0 0 1</orientation></pose>
    <mass>0.5</mass>                      <!-- kg, what the action believes -->
    <size>0.05 0.05 0.16</size>           <!-- bounding box, m -->
  </object>
  <obstacle name="table">
    <pose><position>0.45 0 -0.01</position></pose>
    <size>0.8 1.2 0.02</size>
  </obstacle>

  <state name="approach" type="move">
    <movement>free</movement>
    <hand_shape>open</hand_shape>
    <!-- the canonical top-down grasp orientation, kept by the later waypoints -->
    <trajectory frame="object"><position>0 0 0.15</position><orientation>0 0 0 1</orientation></trajectory>
  </state>
  <state name="preshape_hand" type="move">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp_preshape</hand_shape>
    <trajectory frame="object"><position>0 0 0</position></trajectory>
  </state>
  <state name="grasp_object" type="grasp">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
  </state>
  <state name="lift_object" type="transport">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
    <trajectory frame="object"><position>0 0 0.15</position></trajectory>
  </state>
  <state name="success_end" type="success"/>
  <state name="fail_end" type="failure"/>

  <transition origin="approach" destination="preshape_hand"><success/></transition>
  <transition origin="preshape_hand" destination="grasp_object"><success/></transition>
  <transition origin="grasp_object" destination="lift_object"><success/><grasp_stable/></transition>
  <transition origin="lift_object" destination="fail_end"><grasp_lost/></transition>
  <transition origin="lift_object" destination="success_end"><success/><grasp_stable/></transition>
</statemachine>
