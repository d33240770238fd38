"""Facts about the simulated scene that more than one service needs, whatever the arm (esb_robots.mujoco_scene
builds the scene to them)."""

TAG_FAMILY = "tag36h11"
TAG_ID = 0
TAG_SIZE_M = 0.12  # edge of the tag's outer black square [m]; used by solvePnP in vision

# Frames every arm has under these names (sites in MuJoCo, frames in pinocchio), shared by the services.
EE_SITE = "ee"  # the end effector (the iiwa's flange, 0.126 m beyond joint 6)
CAMERA_SITE = "camera"  # the wrist camera's optical frame: z forward, x right, y down
TAG_SITE = "tag"  # tag centre; z out of the tag face
