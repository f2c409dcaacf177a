from glob import glob

from setuptools import find_packages, setup

package_name = 'minjerk_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='minjerk_ros maintainers',
    maintainer_email='maintainer@example.com',
    description='Minimum-jerk reference velocity node (straight and via-point movements)',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'minjerk_node = minjerk_ros.ros.node:main',
            'minjerk_stream = minjerk_ros.ros.stream_node:main',
            'minjerk_plot = minjerk_ros.tools.plot_cli:main',
            'minjerk_record = minjerk_ros.tools.record:main',
            'minjerk_admittance_sim = minjerk_ros.tools.admittance_sim:main',
        ],
    },
)
