"""The ROS side every M3imic node shares.

``convert``: message fields <-> NumPy (stamps, wxyz quaternions, poses);
``references``: the reference messages' encoders and their one decoder;
``node_main``: the ``main()`` of every node executable.
"""
