from setuptools import find_packages, setup

PACKAGE = "fingertip_model"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "scenes/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Fingertip slip-detection maintainers",
    maintainer_email="maintainers@fingertip-slip.dev",
    description="Cantilever-chain model of a soft fingertip sliding on a plane.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "fingertip-sim = fingertip_model.cli:main",
            "fingertip-bench = fingertip_model.benchmark.__main__:main",
            "model_node = fingertip_model.nodes.model_node:main",
        ],
    },
)
