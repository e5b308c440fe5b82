# Franka FR3: the paper's three virtual buttons ("stickers") as balls, the green one too: the
# built-in map up to session 17 (`unitac react --robot fr3 --map examples/maps/fr3_paper_stickers.yaml`).
# Its green ball on link 2 cannot be decided from the joint torques (`unitac regions check
# --robot fr3 --map examples/maps/fr3_paper_stickers.yaml` warns): the built-in map makes the
# whole of link 2 the green button instead.
# A touch on a button picks up the
# block of the same colour from the table in front of the robot. Each button is a ball in its
# link's frame [m], so it moves with the arm. Each is centred on the marker of the paper layout
# on that link (`unitac markers --robot fr3 --layout paper`): the touch sensor is trained on
# the markers and is most accurate there, as a sticker put where the operator was trained to
# touch. The radius is the paper's accuracy threshold (12 cm). Touches elsewhere are unmapped.
format: unitac.regions
version: 1
robot: fr3
dispatch: {debounce_s: 0.3, cooldown_s: 1.0, settle_s: 1.2, confirm_s: 0.25}
regions:
  - name: green_button
    link: fr3_link2
    sphere: {center: [0.007, -0.078, 0.095], radius: 0.12}
    action: {name: pick_block, colour: green}
    doc: on link 2, near the base (paper-layout marker 1)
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
