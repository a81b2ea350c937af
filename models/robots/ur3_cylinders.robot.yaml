# The light UR3: the same kinematics, limits, tool and gains as ur3, one cylinder per link.
description: ur3
model: package://fml_drake_models/ur3_cylinders.urdf
