# The arm of a scenario that names none.
description: ur3
