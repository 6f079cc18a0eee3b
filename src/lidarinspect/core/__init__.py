"""Core data model: :class:`PointCloud`, :class:`LabelledMesh`, class schemas and the error tree. Imports nothing else of ours."""

from .errors import (
    LidarInspectError,
    MissingDependency,
    MissingField,
    MissingTool,
    NonFiniteError,
    ParameterError,
    PointCloudError,
    ReadError,
    RegistrationError,
    SchemaMismatch,
    TopicNotFound,
    UnsupportedFormat,
    WriteError,
)
from .mesh import LabelledMesh
from .pointcloud import FIELD_DTYPES, PointCloud, auto_offset
from .schema import (
    CATENARY,
    IGNORE,
    S3DIS,
    ClassInfo,
    ClassSchema,
    get_schema,
    list_schemas,
    register_schema,
)

__all__ = [
    "PointCloud",
    "LabelledMesh",
    "FIELD_DTYPES",
    "auto_offset",
    "ClassInfo",
    "ClassSchema",
    "CATENARY",
    "S3DIS",
    "IGNORE",
    "get_schema",
    "list_schemas",
    "register_schema",
    "LidarInspectError",
    "ReadError",
    "RegistrationError",
    "TopicNotFound",
    "NonFiniteError",
    "WriteError",
    "UnsupportedFormat",
    "MissingField",
    "SchemaMismatch",
    "PointCloudError",
    "ParameterError",
    "MissingDependency",
    "MissingTool",
]
