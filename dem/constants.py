"""Physical and numerical constants with one home each."""

#: standard gravity (m/s²)
STANDARD_GRAVITY = 9.81
#: contact bonds are installed across gaps up to this fraction of the smallest radius
#: (touching within round-off: a settled packing's contacts overlap or nearly so)
BOND_GAP_FACTOR = 1e-9
#: servo gain α of a wall group: velocity = α · force error / (stiffness · dt), capped
DEFAULT_SERVO_GAIN = 0.5
#: states of a particle–wall contact (``Contacts.pw_bond``): a wall bond forms only when
#: the contact does, so the kernel must tell "apart" from "touching, bond already broken"
WALL_APART, WALL_BONDED, WALL_TOUCHING = 0, 1, 2
