<?xml version="1.0" encoding="UTF-8"?>
<!-- Pick and place: the seven primitive actions of the paper's
     demonstrations (§IV): approach, preshape, grasp, lift and move, move
     down, release, move away. The object is set down 20 cm to the side. -->
<statemachine name="pick_and_place" initial="approach">
  <object name="bottle">
    <pose><position>0.45 0.00 0.08</position><orientation>0 0 0 1</orientation></pose>
    <mass>0.5</mass>
    <size>0.05 0.05 0.16</size>
  </object>
  <obstacle name="table">
    <pose><position>0.45 0 -0.01</position></pose>
    <size>0.8 1.2 0.02</size>
  </obstacle>

  <!-- 1. approach: above the object, hand open -->
  <state name="approach" type="move">
    <movement>free</movement>
    <hand_shape>open</hand_shape>
    <!-- the canonical top-down grasp orientation, kept by the later waypoints -->
    <trajectory frame="object"><position>0 0 0.15</position><orientation>0 0 0 1</orientation></trajectory>
  </state>
  <!-- 2. preshape: down to the grasp height, hand preshaped -->
  <state name="preshape" type="move">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp_preshape</hand_shape>
    <trajectory frame="object"><position>0 0 0</position></trajectory>
  </state>
  <!-- 3. grasp -->
  <state name="grasp" type="grasp">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
  </state>
  <!-- 4. lift and move: up, then across -->
  <state name="lift_and_move" type="transport">
    <movement>free</movement>
    <hand_shape>pinch_grasp</hand_shape>
    <trajectory frame="object">
      <waypoint><position>0 0 0.15</position></waypoint>
      <waypoint><position>0 0.20 0.15</position></waypoint>
    </trajectory>
  </state>
  <!-- 5. move down: set the object on the table -->
  <state name="move_down" type="transport">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
    <trajectory frame="object"><position>0 0.20 0</position></trajectory>
  </state>
  <!-- 6. release -->
  <state name="release" type="release">
    <movement>guarded</movement>
    <hand_shape>open</hand_shape>
  </state>
  <!-- 7. move away -->
  <state name="move_away" type="move">
    <movement>free</movement>
    <hand_shape>open</hand_shape>
    <trajectory frame="object"><position>0 0.20 0.15</position></trajectory>
  </state>
  <state name="success_end" type="success"/>
  <state name="fail_end" type="failure"/>

  <transition origin="approach" destination="fail_end"><collision/></transition>
  <transition origin="approach" destination="preshape"><success/></transition>
  <transition origin="preshape" destination="grasp"><success/></transition>
  <transition origin="grasp" destination="lift_and_move"><success/><grasp_stable/></transition>
  <transition origin="lift_and_move" destination="fail_end"><grasp_lost/></transition>
  <transition origin="lift_and_move" destination="fail_end"><collision/></transition>
  <transition origin="lift_and_move" destination="move_down"><success/><grasp_stable/></transition>
  <transition origin="move_down" destination="fail_end"><grasp_lost/></transition>
  <transition origin="move_down" destination="release"><success/></transition>
  <transition origin="release" destination="move_away"><success/></transition>
  <transition origin="move_away" destination="fail_end"><collision/></transition>
  <transition origin="move_away" destination="success_end"><success/></transition>
</statemachine>
