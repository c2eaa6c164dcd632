#!/bin/sh
# Study 2 (docs/studies.md): panel radius against the sensor baseline, ultrasonic vs laser.
# The target tag sits 0.17 m past the crease (the default) or, on panels too small for that,
# on the panel's top (y = crease_y + R sin 25°), so that the camera always sees it.
set -e
CF=${CF:-.venv/bin/cdpr-follow}
OUT=${OUT:-runs/studies/curvature}
S35='[[0,-0.035,0],[0.0303,0.0175,0],[-0.0303,0.0175,0]]'
S70='[[0,-0.07,0],[0.0606,0.035,0],[-0.0606,0.035,0]]'
S100='[[0,-0.1,0],[0.0866,0.05,0],[-0.0866,0.05,0]]'
for R in 0.9 0.5 0.3 0.2 0.14 0.1 0.07; do
  Y=$(python3 -c "import math; print(round(0.55 + min(0.17, $R*math.sin(math.radians(25))), 4))")
  $CF sweep acrobot --set "tags.target.xy=[0.6,$Y]" --grid surface.radius=$R \
      --grid task.law=gpm,gpm-full --grid sensors.kind=ultrasonic,laser \
      --grid "sensors.positions=$S35,$S70,$S100" --seeds 2 --out "$OUT/R$R"
done
