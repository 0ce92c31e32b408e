from setuptools import setup

setup()  # metadata, packages and data files: setup.cfg
