from glob import glob

from setuptools import find_packages, setup

PACKAGE = "fingertip_sensors"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", ["config/micro_sensor.yaml", "config/pd3.yaml"]),
        (f"share/{PACKAGE}/config", ["config/fastdds_two_hosts.xml"]),
        (f"share/{PACKAGE}/sessions", sorted(glob("sessions/*.yaml"))),
        (f"share/{PACKAGE}/layouts", ["layouts/fingertip.json"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Fingertip slip-detection maintainers",
    maintainer_email="maintainers@fingertip-slip.dev",
    description="Fingertip force-sensor drivers, device emulator and bag replay/record.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "micro_sensor_driver = fingertip_sensors.nodes.sensor_driver:micro_sensor_main",
            "pd3_driver = fingertip_sensors.nodes.sensor_driver:pd3_main",
            "sensor_emulator = fingertip_sensors.nodes.sensor_emulator:main",
            "bag_replay = fingertip_sensors.nodes.bag_replay:main",
            "bag_record = fingertip_sensors.nodes.bag_record:main",
            "bag_reindex = fingertip_sensors.nodes.bag_reindex:main",
            "slip_detector = fingertip_sensors.nodes.slip_detector:main",
            "fingertip-detect = fingertip_sensors.detection.offline:main",
            "fingertip-detect-eval = fingertip_sensors.detection.evaluate:main",
            "fingertip-trials = fingertip_sensors.detection.trials:main",
            "run_scene = fingertip_sensors.nodes.run_scene:main",
            "fingertip-run = fingertip_sensors.nodes.run_scene:console_main",
            "stage_emulator = fingertip_sensors.nodes.stage_emulator:main",
            "live_view = fingertip_sensors.nodes.live_view:main",
        ],
    },
)
