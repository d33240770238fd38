"""esb-stack simulator service: MuJoCo iiwa 7 with an FRI-like joint interface (run: python -m esb_simulator)."""

from esb_robots.gl import select_gl_backend

select_gl_backend()  # before anything imports mujoco: the GL backend is fixed at mujoco's import
