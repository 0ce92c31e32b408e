from setuptools import setup

setup()  # metadata, packages, data files and entry points: setup.cfg
