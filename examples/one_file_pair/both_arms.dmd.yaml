# The URDF welded to the world; its one model instance `both` holds both arms.
directives:
- add_model:
    name: both
    file: package://one_file_pair/both_arms.urdf
- add_weld:
    parent: world
    child: both::base
