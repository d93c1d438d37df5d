"""The robot side of stitchsim: a Panda-kinematics arm with a needle driver in MuJoCo, or
the dVRK PSM with the large needle driver through a port.

Modules, one concept each:

* ``frames``      tissue-plane mm <-> world m (the only place that converts them)
* ``config``      RobotConfig, the scenario's ``[robot]`` table, and its validation
* ``scene``       the compiled MuJoCo scene for a block size, placement, grasp and needle
* ``scene_common`` what scene, needle and forceps share (TissueBlock, table footprint)
* ``needle_model`` the needle in the scene (NeedleGeometry, its capsules and sites)
* ``forceps``     the second arm (counter-traction) and its forceps
* ``psm``         the dVRK PSM (modified DH of the dVRK's configuration files) as MjSpec
* ``psm_scene``   the scene with the PSM(s) at their ports (``[robot] kind = "psm"``)
* ``stitch``      the stitch's needle poses per insertion step and their sub-waypoints
* ``ik``          mink inverse kinematics along the stitch
* ``trajectory``  JointTrajectory and its JSON / CSV writers
* ``replay``      dynamic replay (mj_step) with the tissue's load on the needle
* ``feasibility`` per-waypoint checks and the feasible / infeasible verdict
* ``arm_option``  the command line's ``--robot panda|psm``
"""
