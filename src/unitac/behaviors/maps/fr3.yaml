# Franka FR3: the paper's three virtual buttons ("stickers"). A touch on a button picks up the
# block of the same colour from the table in front of the robot.
# - red and yellow are balls in their link's frame [m], so they move with the arm, centred on
#   the marker of the paper layout on that link (`unitac markers --robot fr3 --layout paper`):
#   the touch sensor is trained on the markers and is most accurate there. The radius is the
#   paper's accuracy threshold (12 cm).
# - green is the whole of link 2 (the paper: "a lower joint link close to Franka's base"). A
#   touch on link 2 loads joints 1 and 2 only: two torques cannot say where on the link it was,
#   so a 12 cm ball on it can never be told from the rest of the link (`unitac regions check`:
#   0 % of its touches decidable at p >= 0.9), while the link as a whole is (90 %). The paper's
#   ball is kept in examples/maps/fr3_paper_stickers.yaml (`--map`) for comparison.
# Touches elsewhere are unmapped.
format: unitac.regions
version: 1
robot: fr3
dispatch: {debounce_s: 0.3, cooldown_s: 1.0, settle_s: 1.2, confirm_s: 0.25}
regions:
  - name: green_button
    label: fr3_link2
    action: {name: pick_block, colour: green}
    doc: the whole of link 2, near the base (two torques cannot place a touch on it)
  - name: red_button
    link: fr3_link4
    sphere: {center: [-0.008, 0.028, 0.104], radius: 0.12}
    action: {name: pick_block, colour: red}
    doc: on link 4 (the elbow), at middle height (paper-layout marker 4)
  - name: yellow_button
    link: fr3_link7
    sphere: {center: [0.006, 0.049, 0.083], radius: 0.12}
    action: {name: pick_block, colour: yellow}
    doc: on link 7, near the end-effector (paper-layout marker 8)
