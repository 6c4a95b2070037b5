"""An emulated UR5e lab cell on loopback, for the unmodified client libraries.

``remp-robot emulate serve`` runs, in its own process, a UR e-Series controller (RTDE on
30004, dashboard on 29999, script port 30003, the register handshake of ur_rtde's
control script, watchdog, protective and emergency stops, power and brake states), the
OnRobot VGC-10 over Modbus TCP and a frame server for the wrist camera, all driving one
PyBullet world of the sim backend (arm, suction cups, objects).  The lab side
(``remp_robot.backends.ur``) reaches it only over sockets; nothing there imports this
package.  See ``docs/lab-backends.md`` ("Trying a config against the emulator").

Modules: :mod:`.rtde_wire` (packets, recipes, types), :mod:`.controller` (robot, safety
and program state; the control script's registers), :mod:`.arm` (the arm in the world),
:mod:`.servers` (RTDE, dashboard, script sockets; link faults), :mod:`.vgc10` (Modbus),
:mod:`.frames` (camera frames), :mod:`.control` (the ``fault``/``state`` channel),
:mod:`.cell` (everything together).
"""
