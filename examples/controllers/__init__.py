"""Controllers of the user's own, written against ``twin.controllers.interface``
(docs/teleop.md, "Your controller"); each is run by tests/test_controller_plugin.py::

    twin run free-motion --controller slave=examples.controllers.joint_pd:Controller
    twin run free-motion --controller slave=examples.controllers.computed_torque:Controller
    twin run idle --controller master=examples.controllers.spring_home:Controller
"""
