components:
  schemas:
    AliasChangeRead:
      properties:
        alias:
          title: Alias
          type: string
        at:
          format: date-time
          title: At
          type: string
        from_version:
          anyOf:
          - type: integer
          - type: 'null'
          title: From Version
        id:
          title: Id
          type: integer
        key_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Key Id
        model_id:
          title: Model Id
          type: string
        to_version:
          anyOf:
          - type: integer
          - type: 'null'
          title: To Version
        via:
          title: Via
          type: string
      required:
      - id
      - model_id
      - alias
      - from_version
      - to_version
      - key_id
      - via
      - at
      title: AliasChangeRead
      type: object
    AliasPromote:
      additionalProperties: false
      description: 'Move an alias after confirmation: ``expected_current`` is the version the admin saw.'
      properties:
        alias:
          default: production
          pattern: ^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$
          title: Alias
          type: string
        expected_current:
          anyOf:
          - maximum: 1000000000.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: 'the version the alias points at now (null: unset); 409 if not'
          title: Expected Current
        version:
          maximum: 1000000000.0
          minimum: 1.0
          title: Version
          type: integer
      required:
      - version
      title: AliasPromote
      type: object
    AliasRead:
      properties:
        alias:
          title: Alias
          type: string
        model:
          title: Model
          type: string
        version:
          title: Version
          type: integer
      required:
      - model
      - alias
      - version
      title: AliasRead
      type: object
    AliasSet:
      additionalProperties: false
      properties:
        version:
          maximum: 1000000000.0
          minimum: 1.0
          title: Version
          type: integer
      required:
      - version
      title: AliasSet
      type: object
    ArrayLayoutRead:
      properties:
        description:
          title: Description
          type: string
        representation:
          anyOf:
          - type: string
          - type: 'null'
          title: Representation
        shape:
          description: array shape; 'T' is the number of frames
          items:
            anyOf:
            - type: integer
            - type: string
          title: Shape
          type: array
        units:
          title: Units
          type: string
      required:
      - shape
      - units
      - description
      title: ArrayLayoutRead
      type: object
    BodyFrameRead:
      properties:
        facing:
          description: the direction the rest pose faces
          title: Facing
          type: string
        units:
          description: length unit of body and clothing positions
          title: Units
          type: string
        up_axis:
          title: Up Axis
          type: string
      required:
      - units
      - up_axis
      - facing
      title: BodyFrameRead
      type: object
    BodyModelRead:
      description: How to build ``motion.arrays`` and ``shape`` for a synthesis request.
      properties:
        frame:
          $ref: '#/components/schemas/BodyFrameRead'
        joint_names:
          description: 'joints in pose order: pose[:, j] is joint j'
          items:
            type: string
          title: Joint Names
          type: array
        joint_parents:
          description: 'parent index of each joint (-1: the root)'
          items:
            type: integer
          title: Joint Parents
          type: array
        kind:
          title: Kind
          type: string
        name:
          description: the body model identifier, 'anny:<topology>'
          title: Name
          type: string
        pose:
          $ref: '#/components/schemas/ArrayLayoutRead'
        shape_parameters:
          description: the names a request's shape may use, in the model's order, with ranges
          items:
            $ref: '#/components/schemas/ShapeParameterRead'
          title: Shape Parameters
          type: array
        topologies:
          description: topologies the identifier may name
          items:
            type: string
          title: Topologies
          type: array
        topology:
          title: Topology
          type: string
        translation:
          $ref: '#/components/schemas/ArrayLayoutRead'
      required:
      - name
      - kind
      - topology
      - topologies
      - joint_names
      - joint_parents
      - shape_parameters
      - pose
      - translation
      - frame
      title: BodyModelRead
      type: object
    BundleAdd:
      additionalProperties: false
      properties:
        upload_id:
          description: a finished upload of a dataset bundle (zip)
          title: Upload Id
          type: string
      required:
      - upload_id
      title: BundleAdd
      type: object
    DatasetCreate:
      additionalProperties: false
      properties:
        description:
          default: ''
          maxLength: 5000
          title: Description
          type: string
        name:
          pattern: ^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$
          title: Name
          type: string
      required:
      - name
      title: DatasetCreate
      type: object
    DatasetList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/DatasetRead'
          title: Items
          type: array
      required:
      - items
      title: DatasetList
      type: object
    DatasetRead:
      properties:
        content_hash:
          anyOf:
          - type: string
          - type: 'null'
          title: Content Hash
        created_at:
          format: date-time
          title: Created At
          type: string
        description:
          title: Description
          type: string
        id:
          title: Id
          type: string
        name:
          title: Name
          type: string
        sequences:
          default: []
          items:
            $ref: '#/components/schemas/SequenceRead'
          title: Sequences
          type: array
      required:
      - id
      - name
      - description
      - created_at
      title: DatasetRead
      type: object
    DiagnosticJobCreate:
      additionalProperties: false
      properties:
        kind:
          enum:
          - noop
          - sleep
          title: Kind
          type: string
        params:
          additionalProperties: true
          description: 'sleep: {"seconds": 0-3600} (default 1); noop: none'
          title: Params
          type: object
      required:
      - kind
      title: DiagnosticJobCreate
      type: object
    Error:
      properties:
        detail:
          description: 'what went wrong; for invalid_data: message, file, frame, field, value (or a list
            of problems)'
        error:
          description: stable code, e.g. not_found, invalid_data
          type: string
      required:
      - error
      - detail
      title: Error
      type: object
    GarmentSize:
      additionalProperties: false
      description: 'A garment''s size as ratios to the body (clothlayer.garment_sizes); missing: its default.'
      properties:
        girth:
          anyOf:
          - maximum: 2.0
            minimum: 1.0
            type: number
          - type: 'null'
          description: 'tshirt only: girth above the hem / the body''s there (default 1.2)'
          title: Girth
        length:
          anyOf:
          - maximum: 1.0
            minimum: 0.1
            type: number
          - type: 'null'
          description: 'skirt: of waist-to-floor (0.1-0.95, default 0.45); dress: chest band to hem /
            chest band to floor (0.2-0.95, 0.55); tshirt: neck base to hem / neck base to crotch (0.4-1,
            0.85); trousers: of waist-to-floor (0.2-0.95, 0.8)'
          title: Length
        sleeve:
          anyOf:
          - maximum: 0.9
            minimum: 0.05
            type: number
          - type: 'null'
          description: 'tshirt only: sleeve / arm length (default 0.3)'
          title: Sleeve
        width:
          anyOf:
          - maximum: 4.0
            minimum: 1.0
            type: number
          - type: 'null'
          description: 'skirt, dress: hem circumference / hip girth (1-4, default 1.6 and 1.8); trousers:
            leg girth above the hem / the body leg''s (1-3, 1.4)'
          title: Width
      title: GarmentSize
      type: object
    HealthRead:
      properties:
        checks:
          additionalProperties:
            type: string
          default: {}
          title: Checks
          type: object
        status:
          title: Status
          type: string
      required:
      - status
      title: HealthRead
      type: object
    IngestAccepted:
      properties:
        dataset:
          $ref: '#/components/schemas/DatasetRead'
        job:
          $ref: '#/components/schemas/JobRead'
      required:
      - job
      - dataset
      title: IngestAccepted
      type: object
    JobDetail:
      properties:
        attempts:
          title: Attempts
          type: integer
        cancel_requested:
          title: Cancel Requested
          type: boolean
        created_at:
          format: date-time
          title: Created At
          type: string
        error:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Error
        finished_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Finished At
        id:
          title: Id
          type: string
        kind:
          title: Kind
          type: string
        log:
          default: []
          items:
            $ref: '#/components/schemas/JobLogLineRead'
          title: Log
          type: array
        progress:
          title: Progress
          type: number
        result:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Result
        stage:
          title: Stage
          type: string
        started_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Started At
        state:
          enum:
          - queued
          - running
          - succeeded
          - failed
          - cancelled
          title: State
          type: string
        studio_id:
          title: Studio Id
          type: string
        updated_at:
          format: date-time
          title: Updated At
          type: string
      required:
      - id
      - studio_id
      - kind
      - state
      - stage
      - progress
      - result
      - error
      - attempts
      - cancel_requested
      - created_at
      - started_at
      - finished_at
      - updated_at
      title: JobDetail
      type: object
    JobList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/JobRead'
          title: Items
          type: array
      required:
      - items
      title: JobList
      type: object
    JobLogLineRead:
      properties:
        at:
          format: date-time
          title: At
          type: string
        id:
          title: Id
          type: integer
        level:
          title: Level
          type: string
        message:
          title: Message
          type: string
      required:
      - id
      - at
      - level
      - message
      title: JobLogLineRead
      type: object
    JobRead:
      properties:
        attempts:
          title: Attempts
          type: integer
        cancel_requested:
          title: Cancel Requested
          type: boolean
        created_at:
          format: date-time
          title: Created At
          type: string
        error:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Error
        finished_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Finished At
        id:
          title: Id
          type: string
        kind:
          title: Kind
          type: string
        progress:
          title: Progress
          type: number
        result:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Result
        stage:
          title: Stage
          type: string
        started_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Started At
        state:
          enum:
          - queued
          - running
          - succeeded
          - failed
          - cancelled
          title: State
          type: string
        studio_id:
          title: Studio Id
          type: string
        updated_at:
          format: date-time
          title: Updated At
          type: string
      required:
      - id
      - studio_id
      - kind
      - state
      - stage
      - progress
      - result
      - error
      - attempts
      - cancel_requested
      - created_at
      - started_at
      - finished_at
      - updated_at
      title: JobRead
      type: object
    KeyCreate:
      additionalProperties: false
      properties:
        name:
          default: ''
          maxLength: 200
          title: Name
          type: string
        role:
          default: member
          enum:
          - member
          - admin
          title: Role
          type: string
      title: KeyCreate
      type: object
    KeyCreated:
      properties:
        created_at:
          format: date-time
          title: Created At
          type: string
        id:
          title: Id
          type: string
        key:
          description: the API key; shown only this once
          title: Key
          type: string
        last_used_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Last Used At
        name:
          title: Name
          type: string
        prefix:
          title: Prefix
          type: string
        revoked_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Revoked At
        role:
          title: Role
          type: string
        studio_id:
          title: Studio Id
          type: string
      required:
      - id
      - studio_id
      - name
      - role
      - prefix
      - created_at
      - revoked_at
      - last_used_at
      - key
      title: KeyCreated
      type: object
    KeyRead:
      properties:
        created_at:
          format: date-time
          title: Created At
          type: string
        id:
          title: Id
          type: string
        last_used_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Last Used At
        name:
          title: Name
          type: string
        prefix:
          title: Prefix
          type: string
        revoked_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Revoked At
        role:
          title: Role
          type: string
        studio_id:
          title: Studio Id
          type: string
      required:
      - id
      - studio_id
      - name
      - role
      - prefix
      - created_at
      - revoked_at
      - last_used_at
      title: KeyRead
      type: object
    ModelList:
      properties:
        items:
          items:
            $ref: '#/components/schemas/ModelRead'
          title: Items
          type: array
      required:
      - items
      title: ModelList
      type: object
    ModelRead:
      properties:
        aliases:
          additionalProperties:
            type: integer
          title: Aliases
          type: object
        created_at:
          format: date-time
          title: Created At
          type: string
        name:
          title: Name
          type: string
        versions:
          items:
            type: integer
          title: Versions
          type: array
      required:
      - name
      - created_at
      - versions
      - aliases
      title: ModelRead
      type: object
    MotionArrays:
      additionalProperties: false
      properties:
        fps:
          default: 30.0
          exclusiveMinimum: 0.0
          maximum: 1000.0
          title: Fps
          type: number
        pose:
          description: (T, J, 3) joint rotation vectors, radians, each component within +-100; the same
            J on every frame; T at most 108000
          items:
            items:
              items:
                maximum: 100.0
                minimum: -100.0
                type: number
              maxItems: 3
              minItems: 3
              type: array
            maxItems: 512
            minItems: 1
            type: array
          maxItems: 108000
          minItems: 1
          title: Pose
          type: array
        translation:
          description: (T, 3) root translation, metres, each within +-10000
          items:
            items:
              maximum: 10000.0
              minimum: -10000.0
              type: number
            maxItems: 3
            minItems: 3
            type: array
          maxItems: 108000
          minItems: 1
          title: Translation
          type: array
      required:
      - pose
      - translation
      title: MotionArrays
      type: object
    MotionInput:
      additionalProperties: false
      description: 'Exactly one of: inline arrays, an uploaded BVH, a stored dataset sequence, a walk.'
      properties:
        arrays:
          anyOf:
          - $ref: '#/components/schemas/MotionArrays'
          - type: 'null'
        bvh_upload_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Bvh Upload Id
        fps:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000.0
            type: number
          - type: 'null'
          description: 'frame rate of inline arrays or a stored sequence (overrides theirs); for a BVH
            clip the output rate it is resampled to, for a walk its rate (default: the model''s)'
          title: Fps
        sequence_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Sequence Id
        walk:
          anyOf:
          - $ref: '#/components/schemas/WalkInput'
          - type: 'null'
          description: a procedural walk on the model's body, at fps
      title: MotionInput
      type: object
    QualityRead:
      description: The core's quality report of a synthesized sequence (clothlayer.synthesis.quality).
      properties:
        frames_out_of_range:
          title: Frames Out Of Range
          type: number
        inputs_out_of_range:
          additionalProperties:
            type: number
          description: per input column that left its training range, the share of frames
          title: Inputs Out Of Range
          type: object
        jitter_mm:
          description: mean second difference of the vertices, mm/frame²
          title: Jitter Mm
          type: number
        max_vertex_speed:
          description: fastest vertex between two frames, m/s
          title: Max Vertex Speed
          type: number
        motion_jitter_mm:
          description: the mean garment's carried by the body through the same frames
          title: Motion Jitter Mm
          type: number
        motion_stretch_max:
          description: the mean garment's carried by the body through the same frames
          title: Motion Stretch Max
          type: number
        penetration_max_mm:
          description: deepest garment vertex inside the body
          title: Penetration Max Mm
          type: number
        penetration_share:
          description: share of garment vertices (all frames) more than 2 mm inside the body
          title: Penetration Share
          type: number
        penetration_share_worst_frame:
          title: Penetration Share Worst Frame
          type: number
        reasons:
          items:
            type: string
          title: Reasons
          type: array
        resolved_max_mm:
          anyOf:
          - type: number
          - type: 'null'
          description: 'deepest vertex inside the body before the collision pass (None: off)'
          title: Resolved Max Mm
        resolved_share:
          description: share of garment vertices the collision pass moved out of the body
          title: Resolved Share
          type: number
        stretch_max:
          title: Stretch Max
          type: number
        stretch_mean:
          title: Stretch Mean
          type: number
        stretch_min:
          description: edge length over the training garment's
          title: Stretch Min
          type: number
        training_jitter_mm:
          anyOf:
          - type: number
          - type: 'null'
          description: 'the training data''s, at the synthesis frame rate (None: not stored)'
          title: Training Jitter Mm
        training_max_vertex_speed:
          anyOf:
          - type: number
          - type: 'null'
          title: Training Max Vertex Speed
        training_stretch_max:
          anyOf:
          - type: number
          - type: 'null'
          title: Training Stretch Max
        verdict:
          enum:
          - ok
          - warning
          - poor
          title: Verdict
          type: string
      required:
      - penetration_max_mm
      - penetration_share
      - penetration_share_worst_frame
      - stretch_min
      - stretch_mean
      - stretch_max
      - training_stretch_max
      - motion_stretch_max
      - jitter_mm
      - training_jitter_mm
      - motion_jitter_mm
      - max_vertex_speed
      - training_max_vertex_speed
      - inputs_out_of_range
      - frames_out_of_range
      - resolved_max_mm
      - resolved_share
      - verdict
      - reasons
      title: QualityRead
      type: object
    ResultRead:
      properties:
        created_at:
          format: date-time
          title: Created At
          type: string
        downloads:
          additionalProperties:
            type: string
          title: Downloads
          type: object
        id:
          title: Id
          type: string
        model:
          title: Model
          type: string
        n_frames:
          title: N Frames
          type: integer
        n_vertices:
          title: N Vertices
          type: integer
        quality:
          anyOf:
          - $ref: '#/components/schemas/QualityRead'
          - type: 'null'
          description: quality report and verdict (None for results made before it existed)
        version:
          title: Version
          type: integer
        warnings:
          items:
            type: string
          title: Warnings
          type: array
      required:
      - id
      - model
      - version
      - n_frames
      - n_vertices
      - warnings
      - created_at
      - downloads
      title: ResultRead
      type: object
    SequenceCreate:
      additionalProperties: false
      properties:
        body_upload_id:
          anyOf:
          - type: string
          - type: 'null'
          description: 'a finished upload of the body (.npz, see docs/dataset-format.md); omit it for
            a raw capture: the body is then estimated under the clothing (the clothing must be the whole
            dressed person)'
          title: Body Upload Id
        clothing_upload_id:
          description: 'a finished upload: OBJ/PLY zip or tar, NPZ, PC2, or a USD mesh cache'
          title: Clothing Upload Id
          type: string
        format:
          anyOf:
          - enum:
            - zip
            - tar
            - npz
            - pc2
            - usd
            type: string
          - type: 'null'
          description: 'clothing file format; default: from the upload''s filename'
          title: Format
        fps:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000.0
            type: number
          - type: 'null'
          title: Fps
        name:
          pattern: ^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$
          title: Name
          type: string
        parameters:
          additionalProperties:
            anyOf:
            - maximum: 1000000.0
              minimum: -1000000.0
              type: number
            - items:
                maximum: 1000000.0
                minimum: -1000000.0
                type: number
              maxItems: 64
              type: array
          description: 'per-sequence semantic parameters (material, fit...): numbers in [-1e6, 1e6] or
            lists of at most 64 of them'
          title: Parameters
          type: object
        rest_mesh_upload_id:
          anyOf:
          - type: string
          - type: 'null'
          description: rest mesh for PC2 caches
          title: Rest Mesh Upload Id
        units:
          default: auto
          description: 'length unit of the clothing file; ''auto'' (the default) detects it: from the
            person''s size for a raw capture, from the clothing''s size on its body otherwise (logged).
            A declared unit the data contradict is refused'
          enum:
          - auto
          - m
          - cm
          - mm
          title: Units
          type: string
        up_axis:
          default: auto
          description: 'up axis of the clothing file; ''auto'' (the default) detects it: the person''s
            longest extent for a raw capture, the orientation that puts the clothing on its body otherwise
            (logged). A declared axis the data contradict is refused'
          enum:
          - auto
          - y
          - z
          title: Up Axis
          type: string
      required:
      - name
      - clothing_upload_id
      title: SequenceCreate
      type: object
    SequenceRead:
      properties:
        created_at:
          format: date-time
          title: Created At
          type: string
        id:
          title: Id
          type: string
        metadata:
          additionalProperties: true
          description: 'how the sequence was ingested: parameters, units, and for an estimated body its
            model and per-frame outside_fraction / outside_max_mm'
          title: Metadata
          type: object
        n_frames:
          anyOf:
          - type: integer
          - type: 'null'
          title: N Frames
        n_vertices:
          anyOf:
          - type: integer
          - type: 'null'
          title: N Vertices
        name:
          title: Name
          type: string
        sha256:
          anyOf:
          - type: string
          - type: 'null'
          title: Sha256
        state:
          title: State
          type: string
      required:
      - id
      - name
      - state
      - sha256
      - n_frames
      - n_vertices
      - created_at
      title: SequenceRead
      type: object
    SequencesAdd:
      additionalProperties: false
      properties:
        body_model:
          default: anny:anny
          description: body model fitted to sequences without a body upload ('anny:<topology>')
          title: Body Model
          type: string
        estimation:
          additionalProperties: true
          description: 'body-estimation options (docs/estimation.md), each optional, the service''s protocol
            by default: init_iterations, track_iterations and refine_iterations (integers >= 1: effort,
            speed against fit), threads (integer >= 1), margin (metres >= 0 the body keeps inside the
            clothing), hand_weight (>= 0, 1 for data whose hands are modelled), lowpass_frames (integer
            >= 0, 0 and 1: no low-pass); any other name is refused'
          title: Estimation
          type: object
        sequences:
          items:
            $ref: '#/components/schemas/SequenceCreate'
          maxItems: 1000
          minItems: 1
          title: Sequences
          type: array
      required:
      - sequences
      title: SequencesAdd
      type: object
    ShapeParameterRead:
      properties:
        default:
          description: the value of a parameter left out of a request's shape
          title: Default
          type: number
        description:
          description: what the ends of the range mean
          title: Description
          type: string
        max:
          description: largest accepted value
          title: Max
          type: number
        min:
          description: smallest accepted value
          title: Min
          type: number
        name:
          title: Name
          type: string
      required:
      - name
      - min
      - max
      - default
      - description
      title: ShapeParameterRead
      type: object
    SimulatedDatasetCreate:
      additionalProperties: false
      description: 'A dataset of simulated garments: every material x size x motion on one body.'
      properties:
        around:
          default: 48
          description: 'skirt/dress resolution: around'
          maximum: 256.0
          minimum: 8.0
          title: Around
          type: integer
        body_model:
          default: anny:anny
          description: the collider ('anny:<topology>')
          title: Body Model
          type: string
        description:
          default: ''
          maxLength: 5000
          title: Description
          type: string
        garment:
          default: skirt
          description: procedural garment (clothlayer.garment_sizes)
          enum:
          - skirt
          - dress
          - tshirt
          - trousers
          title: Garment
          type: string
        iterations:
          default: 5
          maximum: 50.0
          minimum: 1.0
          title: Iterations
          type: integer
        materials:
          description: 'preset names (clothlayer MATERIAL_PRESETS) or parameter maps such as {"preset":
            "silk", "density": 0.1}; out-of-range values are refused'
          items:
            anyOf:
            - type: string
            - additionalProperties: true
              type: object
          maxItems: 32
          minItems: 1
          title: Materials
          type: array
        motion:
          $ref: '#/components/schemas/WalkMotion'
          description: one motion (or give motions instead)
        motions:
          anyOf:
          - items:
              $ref: '#/components/schemas/WalkMotion'
            maxItems: 16
            minItems: 1
            type: array
          - type: 'null'
          description: several motions, each simulated for every material x size, all at one fps; exclusive
            with motion
          title: Motions
        name:
          pattern: ^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$
          title: Name
          type: string
        preroll_frames:
          default: 20
          maximum: 300.0
          minimum: 0.0
          title: Preroll Frames
          type: integer
        rings:
          default: 16
          description: 'skirt/dress resolution: rings'
          maximum: 128.0
          minimum: 2.0
          title: Rings
          type: integer
        shape:
          additionalProperties:
            maximum: 1.0
            minimum: 0.0
            type: number
          description: Anny phenotypes, each in [0, 1] (names checked by the job)
          title: Shape
          type: object
        sizes:
          items:
            $ref: '#/components/schemas/GarmentSize'
          maxItems: 32
          minItems: 1
          title: Sizes
          type: array
        subdivisions:
          default: 0
          description: 'tshirt/trousers resolution: midpoint subdivisions of the body''s triangles'
          maximum: 2.0
          minimum: 0.0
          title: Subdivisions
          type: integer
        substeps:
          default: 10
          maximum: 100.0
          minimum: 1.0
          title: Substeps
          type: integer
      required:
      - name
      title: SimulatedDatasetCreate
      type: object
    SimulationAccepted:
      properties:
        dataset:
          $ref: '#/components/schemas/DatasetRead'
        job:
          $ref: '#/components/schemas/JobRead'
      required:
      - job
      - dataset
      title: SimulationAccepted
      type: object
    StudioCreate:
      additionalProperties: false
      properties:
        name:
          maxLength: 200
          minLength: 1
          title: Name
          type: string
      required:
      - name
      title: StudioCreate
      type: object
    StudioRead:
      properties:
        created_at:
          format: date-time
          title: Created At
          type: string
        id:
          title: Id
          type: string
        name:
          title: Name
          type: string
      required:
      - id
      - name
      - created_at
      title: StudioRead
      type: object
    SynthesisAccepted:
      properties:
        job:
          $ref: '#/components/schemas/JobRead'
        warnings:
          default: []
          items:
            type: string
          title: Warnings
          type: array
      required:
      - job
      title: SynthesisAccepted
      type: object
    SynthesisCreate:
      additionalProperties: false
      properties:
        extrapolation:
          default: bounded
          description: 'bounded: inputs and PCA coefficients saturate softly at their training ranges;
            free: the bare regression'
          enum:
          - bounded
          - free
          title: Extrapolation
          type: string
        include_body:
          default: false
          title: Include Body
          type: boolean
        motion:
          $ref: '#/components/schemas/MotionInput'
        parameters:
          additionalProperties:
            anyOf:
            - maximum: 1000000.0
              minimum: -1000000.0
              type: number
            - items:
                maximum: 1000000.0
                minimum: -1000000.0
                type: number
              maxItems: 64
              type: array
          description: semantic parameters by the names used in training (numbers in [-1e6, 1e6] or lists
            of at most 64)
          title: Parameters
          type: object
        resolve_collisions:
          default: true
          description: move garment vertices inside the body out, with their neighbours
          title: Resolve Collisions
          type: boolean
        shape:
          additionalProperties:
            maximum: 1.0
            minimum: 0.0
            type: number
          description: body shape (phenotypes, each in [0, 1])
          title: Shape
          type: object
      required:
      - motion
      title: SynthesisCreate
      type: object
    TrainingConfigIn:
      additionalProperties: false
      description: Training options (clothlayer ``TrainingConfig``); a missing one keeps its default.
      properties:
        association_frames:
          anyOf:
          - maximum: 64.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: 'frames the association is made on; each clothing vertex keeps the one whose offsets
            vary least over the training frames (1-64, 1: the reference frame alone)'
          title: Association Frames
        feature_smoothing:
          anyOf:
          - maximum: 31.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: 'frames of the motion features'' moving average (1-31, 1: off)'
          title: Feature Smoothing
        hidden_units:
          anyOf:
          - items:
              maximum: 4096.0
              minimum: 1.0
              type: integer
            maxItems: 8
            minItems: 1
            type: array
          - type: 'null'
          description: hidden layer sizes (1-8 layers of 1-4096 units)
          title: Hidden Units
        max_iterations:
          anyOf:
          - maximum: 100000.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: L-BFGS iteration cap (1-100000)
          title: Max Iterations
        n_components:
          anyOf:
          - maximum: 10000.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: 'PCA components (1-10000; null: all; default 40)'
          title: N Components
        n_fuzzy:
          anyOf:
          - maximum: 32.0
            minimum: 1.0
            type: integer
          - type: 'null'
          description: body vertices per clothing vertex (1-32)
          title: N Fuzzy
        noise_copies:
          anyOf:
          - maximum: 64.0
            minimum: 0.0
            type: integer
          - type: 'null'
          description: noisy replicas of each frame (0-64)
          title: Noise Copies
        parameter_noise:
          anyOf:
          - maximum: 10.0
            minimum: 0.0
            type: number
          - type: 'null'
          description: noise on per-sequence parameters, in units of their spread (0-10)
          title: Parameter Noise
        reduce_parameters:
          anyOf:
          - additionalProperties:
              maximum: 64.0
              minimum: 1.0
              type: integer
            type: object
          - type: 'null'
          description: 'vector parameters reduced by PCA first: name -> components (1-64)'
          title: Reduce Parameters
        reference_frame:
          anyOf:
          - maximum: 1000000.0
            minimum: 0.0
            type: integer
          - type: 'null'
          description: its frame (0-1000000)
          title: Reference Frame
        reference_sequence:
          anyOf:
          - maxLength: 128
            type: string
          - type: 'null'
          description: sequence used for the association
          title: Reference Sequence
        seed:
          anyOf:
          - maximum: 4294967295.0
            minimum: 0.0
            type: integer
          - type: 'null'
          description: random seed (0-4294967295)
          title: Seed
        target_error_mm:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000.0
            type: number
          - type: 'null'
          description: 'instead of n_components: the fewest components under this training error, mm (0-1000)'
          title: Target Error Mm
        test_fraction:
          anyOf:
          - exclusiveMaximum: 1.0
            minimum: 0.0
            type: number
          - type: 'null'
          description: share of each sequence's frames held out ([0, 1))
          title: Test Fraction
        validation_fraction:
          anyOf:
          - exclusiveMaximum: 1.0
            minimum: 0.0
            type: number
          - type: 'null'
          description: share of training frames for early stopping ([0, 1))
          title: Validation Fraction
      title: TrainingConfigIn
      type: object
    UploadRead:
      properties:
        completed_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Completed At
        created_at:
          format: date-time
          title: Created At
          type: string
        expires_at:
          format: date-time
          title: Expires At
          type: string
        filename:
          title: Filename
          type: string
        id:
          title: Id
          type: string
        length:
          title: Length
          type: integer
        offset:
          title: Offset
          type: integer
        state:
          title: State
          type: string
        upload_metadata:
          additionalProperties: true
          title: Upload Metadata
          type: object
      required:
      - id
      - length
      - offset
      - state
      - filename
      - upload_metadata
      - created_at
      - expires_at
      - completed_at
      title: UploadRead
      type: object
    VersionCreate:
      additionalProperties: false
      properties:
        config:
          $ref: '#/components/schemas/TrainingConfigIn'
          description: training options (clothlayer TrainingConfig)
        dataset_id:
          title: Dataset Id
          type: string
      required:
      - dataset_id
      title: VersionCreate
      type: object
    VersionRead:
      properties:
        aliases:
          default: []
          items:
            type: string
          title: Aliases
          type: array
        created_at:
          format: date-time
          title: Created At
          type: string
        dataset_hash:
          title: Dataset Hash
          type: string
        dataset_id:
          title: Dataset Id
          type: string
        job_id:
          title: Job Id
          type: string
        manifest:
          additionalProperties: true
          default: {}
          title: Manifest
          type: object
        model:
          title: Model
          type: string
        number:
          title: Number
          type: integer
      required:
      - number
      - model
      - job_id
      - dataset_id
      - dataset_hash
      - created_at
      title: VersionRead
      type: object
    WalkInput:
      additionalProperties: false
      description: 'Anny''s procedural walk (clothlayer.motion.WalkParameters), as the CLI''s ``--walk``.


        The defaults are WalkParameters''; the ranges keep the gait a walk or a run.'
      properties:
        arm_amplitude:
          default: 0.35
          description: arm swing amplitude, radians
          maximum: 1.5
          minimum: 0.0
          title: Arm Amplitude
          type: number
        cadence:
          default: 0.9
          description: gait cycles per second
          maximum: 3.0
          minimum: 0.0
          title: Cadence
          type: number
        frames:
          default: 60
          description: number of frames
          maximum: 18000.0
          minimum: 1.0
          title: Frames
          type: integer
        hip_amplitude:
          default: 0.45
          description: thigh swing amplitude, radians
          maximum: 1.2
          minimum: 0.0
          title: Hip Amplitude
          type: number
        knee_amplitude:
          default: 0.7
          description: peak knee bend, radians
          maximum: 2.0
          minimum: 0.0
          title: Knee Amplitude
          type: number
        phase:
          default: 0.0
          description: cycle phase at frame 0, radians
          maximum: 6.3
          minimum: -6.3
          title: Phase
          type: number
        speed:
          default: 1.0
          description: forward speed, m/s
          maximum: 3.0
          minimum: 0.0
          title: Speed
          type: number
        turn_rate:
          default: 0.0
          description: heading change, radians per second
          maximum: 3.2
          minimum: -3.2
          title: Turn Rate
          type: number
        twist:
          default: 0.08
          description: torso twist amplitude, radians
          maximum: 0.5
          minimum: 0.0
          title: Twist
          type: number
      title: WalkInput
      type: object
    WalkMotion:
      additionalProperties: false
      description: 'The motion: Anny''s procedural walk (speed) or an uploaded BVH clip (bvh_upload_id).'
      properties:
        bvh_upload_id:
          anyOf:
          - type: string
          - type: 'null'
          description: a completed upload of a BVH clip, retargeted onto the body instead of the walk
          title: Bvh Upload Id
        fps:
          default: 30.0
          description: frame rate of the sequences; a BVH clip is resampled to it
          exclusiveMinimum: 0.0
          maximum: 240.0
          title: Fps
          type: number
        frames:
          default: 60
          description: 'recorded frames (of a BVH clip: from start_frame, counted after resampling to
            fps)'
          maximum: 600.0
          minimum: 2.0
          title: Frames
          type: integer
        mirror:
          default: false
          description: 'simulate the motion mirrored left-right (clothlayer.motion.mirror; augmentation:
            list the motion twice for both)'
          title: Mirror
          type: boolean
        speed:
          default: 1.0
          description: 'procedural walk only: forward speed, m/s'
          maximum: 3.0
          minimum: 0.0
          title: Speed
          type: number
        start_frame:
          anyOf:
          - maximum: 1000000.0
            minimum: 0.0
            type: integer
          - type: 'null'
          description: 'BVH only: first frame of the window, at fps (default 0)'
          title: Start Frame
        units:
          anyOf:
          - enum:
            - m
            - cm
            - mm
            type: string
          - type: 'null'
          description: 'BVH only: length unit of the file (default cm)'
          title: Units
      title: WalkMotion
      type: object
    WhoAmI:
      properties:
        key_id:
          title: Key Id
          type: string
        role:
          title: Role
          type: string
        studio_id:
          title: Studio Id
          type: string
      required:
      - key_id
      - studio_id
      - role
      title: WhoAmI
      type: object
info:
  description: 'Learn the clothing layer of dressed-human mesh sequences and synthesize new ones.


    Authenticate with `Authorization: Bearer <key>`. Every error is JSON

    `{"error": "<code>", "detail": ...}`; data errors (code `invalid_data`) carry the file, frame,

    field and value concerned. See docs/api.md for a walk-through.

    '
  title: clothlayer
  version: 0.1.0
openapi: 3.1.0
paths:
  /dashboard/api/jobs:
    post:
      description: 'Queue a diagnostic job (``noop``: is a worker there? ``sleep``: progress and cancel).'
      operationId: run_diagnostic_dashboard_api_jobs_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DiagnosticJobCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Run Diagnostic
      tags:
      - dashboard
  /dashboard/api/jobs/{job_id}/cancel:
    post:
      operationId: cancel_job_dashboard_api_jobs__job_id__cancel_post
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Cancel Job
      tags:
      - dashboard
  /dashboard/api/jobs/{job_id}/retry:
    post:
      description: A new job with the inputs of a failed or cancelled one (409 otherwise).
      operationId: retry_job_dashboard_api_jobs__job_id__retry_post
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Retry Job
      tags:
      - dashboard
  /dashboard/api/keys/{key_id}:
    delete:
      operationId: revoke_key_dashboard_api_keys__key_id__delete
      parameters:
      - in: path
        name: key_id
        required: true
        schema:
          title: Key Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Revoke Key
      tags:
      - dashboard
  /dashboard/api/models/{model_id}/promote:
    post:
      description: Move an alias (``production`` by default) to a version, recorded in the audit trail.
      operationId: promote_dashboard_api_models__model_id__promote_post
      parameters:
      - in: path
        name: model_id
        required: true
        schema:
          title: Model Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AliasPromote'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AliasChangeRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Promote
      tags:
      - dashboard
  /dashboard/api/studios:
    post:
      operationId: create_studio_dashboard_api_studios_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/StudioCreate'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudioRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Studio
      tags:
      - dashboard
  /dashboard/api/studios/{studio_id}/keys:
    post:
      description: The new key is in this answer only; the dashboard shows it once.
      operationId: create_key_dashboard_api_studios__studio_id__keys_post
      parameters:
      - in: path
        name: studio_id
        required: true
        schema:
          title: Studio Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/KeyCreate'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyCreated'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Key
      tags:
      - dashboard
  /healthz:
    get:
      operationId: healthz_healthz_get
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HealthRead'
          description: Successful Response
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Healthz
      tags:
      - operations
  /metrics:
    get:
      description: 'Prometheus metrics, behind a bearer token: ``CLOTHLAYER_METRICS_TOKEN`` or an admin
        key

        (they count every studio''s jobs, so a member key is refused).'
      operationId: metrics_metrics_get
      responses:
        '200':
          content:
            text/plain: {}
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'no metrics token or admin key (codes: unauthorized)'
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a member key (metrics span every studio) (codes: forbidden)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Metrics
      tags:
      - operations
  /readyz:
    get:
      operationId: readyz_readyz_get
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HealthRead'
          description: Successful Response
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/HealthRead'
          description: Service Unavailable
      summary: Readyz
      tags:
      - operations
  /v1/body-model:
    get:
      description: 'Joint names in pose order, shape parameters with their ranges and the pose layout:

        ``motion.arrays.pose`` is ``(T, J, 3)`` rotation vectors in this joint order. A model

        version''s own parameter ranges are in ``GET /v1/models/{name}/versions/{ref}``.'
      operationId: get_body_model_v1_body_model_get
      parameters:
      - description: body model identifier, 'anny:<topology>'
        in: query
        name: model
        required: false
        schema:
          default: anny:anny
          description: body model identifier, 'anny:<topology>'
          maxLength: 200
          title: Model
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/BodyModelRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Body Model
      tags:
      - models
  /v1/datasets:
    get:
      operationId: list_datasets_v1_datasets_get
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DatasetList'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Datasets
      tags:
      - datasets
    post:
      operationId: create_dataset_v1_datasets_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DatasetCreate'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DatasetRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a dataset of that name exists (codes: conflict)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Dataset
      tags:
      - datasets
  /v1/datasets/simulated:
    post:
      description: A new dataset filled by a ``simulate`` job (every material x size, walk or BVH clip).
      operationId: create_simulated_dataset_v1_datasets_simulated_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SimulatedDatasetCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SimulationAccepted'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request is not complete (codes: conflict)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request has expired (codes: gone)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Simulated Dataset
      tags:
      - datasets
  /v1/datasets/{dataset_id}:
    get:
      operationId: get_dataset_v1_datasets__dataset_id__get
      parameters:
      - in: path
        name: dataset_id
        required: true
        schema:
          title: Dataset Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DatasetRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Dataset
      tags:
      - datasets
  /v1/datasets/{dataset_id}/bundle:
    post:
      operationId: add_bundle_v1_datasets__dataset_id__bundle_post
      parameters:
      - in: path
        name: dataset_id
        required: true
        schema:
          title: Dataset Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BundleAdd'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/IngestAccepted'
          description: ingested
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/IngestAccepted'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request is not complete (codes: conflict)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request has expired (codes: gone)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Add Bundle
      tags:
      - datasets
  /v1/datasets/{dataset_id}/sequences:
    post:
      operationId: add_sequences_v1_datasets__dataset_id__sequences_post
      parameters:
      - in: path
        name: dataset_id
        required: true
        schema:
          title: Dataset Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SequencesAdd'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/IngestAccepted'
          description: ingested
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/IngestAccepted'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'sequence names already used, or an upload is not complete (codes: conflict)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request has expired (codes: gone)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Add Sequences
      tags:
      - datasets
  /v1/jobs:
    get:
      operationId: list_jobs_v1_jobs_get
      parameters:
      - in: query
        name: state
        required: false
        schema:
          anyOf:
          - enum:
            - queued
            - running
            - succeeded
            - failed
            - cancelled
            type: string
          - type: 'null'
          title: State
      - in: query
        name: kind
        required: false
        schema:
          anyOf:
          - maxLength: 64
            type: string
          - type: 'null'
          title: Kind
      - description: jobs per page (1-1000)
        in: query
        name: limit
        required: false
        schema:
          default: 100
          description: jobs per page (1-1000)
          maximum: 1000
          minimum: 1
          title: Limit
          type: integer
      - description: jobs skipped (0-1000000000)
        in: query
        name: offset
        required: false
        schema:
          default: 0
          description: jobs skipped (0-1000000000)
          maximum: 1000000000
          minimum: 0
          title: Offset
          type: integer
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobList'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Jobs
      tags:
      - jobs
    post:
      description: 'Diagnostic jobs for operators: ``noop`` (is a worker there?) and ``sleep``.'
      operationId: create_diagnostic_job_v1_jobs_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DiagnosticJobCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Diagnostic Job
      tags:
      - jobs
  /v1/jobs/{job_id}:
    get:
      operationId: get_job_v1_jobs__job_id__get
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobDetail'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Job
      tags:
      - jobs
  /v1/jobs/{job_id}/cancel:
    post:
      operationId: cancel_job_v1_jobs__job_id__cancel_post
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the job has already finished (codes: conflict)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Cancel Job
      tags:
      - jobs
  /v1/jobs/{job_id}/events:
    get:
      description: 'Progress as server-sent events until the job finishes (``event: end``).'
      operationId: job_events_v1_jobs__job_id__events_get
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      - in: query
        name: poll
        required: false
        schema:
          default: 0.5
          maximum: 10
          minimum: 0.05
          title: Poll
          type: number
      responses:
        '200':
          content:
            text/event-stream: {}
          description: 'server-sent events: ''job'', ''log'', ''end'''
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Job Events
      tags:
      - jobs
  /v1/jobs/{job_id}/result:
    get:
      operationId: job_result_v1_jobs__job_id__result_get
      parameters:
      - in: path
        name: job_id
        required: true
        schema:
          title: Job Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ResultRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Job Result
      tags:
      - models
  /v1/keys:
    get:
      operationId: list_keys_v1_keys_get
      responses:
        '200':
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/KeyRead'
                title: Response List Keys V1 Keys Get
                type: array
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Keys
      tags:
      - studios
  /v1/keys/{key_id}:
    delete:
      operationId: revoke_key_v1_keys__key_id__delete
      parameters:
      - in: path
        name: key_id
        required: true
        schema:
          title: Key Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a key cannot revoke itself (codes: conflict)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Revoke Key
      tags:
      - studios
  /v1/me:
    get:
      operationId: whoami_v1_me_get
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/WhoAmI'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Whoami
      tags:
      - studios
  /v1/models:
    get:
      operationId: list_models_v1_models_get
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelList'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Models
      tags:
      - models
  /v1/models/{name}:
    get:
      operationId: get_model_v1_models__name__get
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Model
      tags:
      - models
  /v1/models/{name}/aliases/{alias}:
    delete:
      operationId: delete_alias_v1_models__name__aliases__alias__delete
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      - in: path
        name: alias
        required: true
        schema:
          title: Alias
          type: string
      responses:
        '204':
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Delete Alias
      tags:
      - models
    put:
      operationId: set_alias_v1_models__name__aliases__alias__put
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      - in: path
        name: alias
        required: true
        schema:
          title: Alias
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/AliasSet'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AliasRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Set Alias
      tags:
      - models
  /v1/models/{name}/versions:
    get:
      operationId: list_versions_v1_models__name__versions_get
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/VersionRead'
                title: Response List Versions V1 Models  Name  Versions Get
                type: array
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Versions
      tags:
      - models
    post:
      description: Train a new version on a dataset; the job's result names the version number.
      operationId: create_version_v1_models__name__versions_post
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/VersionCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the dataset has no ingested sequence (codes: conflict)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Version
      tags:
      - models
  /v1/models/{name}/versions/{ref}:
    get:
      operationId: get_version_v1_models__name__versions__ref__get
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      - in: path
        name: ref
        required: true
        schema:
          title: Ref
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/VersionRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Version
      tags:
      - models
  /v1/models/{name}/versions/{ref}/synthesize:
    post:
      description: Synchronous up to ``sync_max_frames`` frames (default 300); otherwise 202 with a job.
      operationId: synthesize_v1_models__name__versions__ref__synthesize_post
      parameters:
      - in: path
        name: name
        required: true
        schema:
          title: Name
          type: string
      - in: path
        name: ref
        required: true
        schema:
          title: Ref
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SynthesisCreate'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ResultRead'
          description: Successful Response
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SynthesisAccepted'
          description: 'long request: poll the job'
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the BVH upload is not complete, or the sequence has no canonical arrays (codes:
            conflict)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'an upload named in the request has expired (codes: gone)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Synthesize
      tags:
      - models
  /v1/results/{result_id}:
    get:
      operationId: get_result_v1_results__result_id__get
      parameters:
      - in: path
        name: result_id
        required: true
        schema:
          title: Result Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ResultRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Result
      tags:
      - models
  /v1/results/{result_id}/files/{fmt}:
    get:
      description: '``npz``, ``zip`` (OBJ per frame), ``pc2``, ``glb`` or ``usdc`` (also as ``usd``).'
      operationId: download_v1_results__result_id__files__fmt__get
      parameters:
      - in: path
        name: result_id
        required: true
        schema:
          title: Result Id
          type: string
      - in: path
        name: fmt
        required: true
        schema:
          title: Fmt
          type: string
      responses:
        '200':
          content:
            application/octet-stream: {}
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Download
      tags:
      - models
  /v1/studios:
    get:
      operationId: list_studios_v1_studios_get
      responses:
        '200':
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/StudioRead'
                title: Response List Studios V1 Studios Get
                type: array
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: List Studios
      tags:
      - studios
    post:
      operationId: create_studio_v1_studios_post
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/StudioCreate'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudioRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a member key (studios are created by admins) (codes: forbidden)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a studio of that name exists (codes: conflict)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Studio
      tags:
      - studios
  /v1/studios/{studio_id}:
    get:
      operationId: get_studio_v1_studios__studio_id__get
      parameters:
      - in: path
        name: studio_id
        required: true
        schema:
          title: Studio Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/StudioRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Get Studio
      tags:
      - studios
  /v1/studios/{studio_id}/keys:
    post:
      operationId: create_key_v1_studios__studio_id__keys_post
      parameters:
      - in: path
        name: studio_id
        required: true
        schema:
          title: Studio Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/KeyCreate'
        required: true
      responses:
        '201':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyCreated'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a member key asking for an admin key (codes: forbidden)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Create Key
      tags:
      - studios
  /v1/uploads:
    options:
      operationId: tus_options_v1_uploads_options
      parameters:
      - in: query
        name: upload_id
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Upload Id
      responses:
        '204':
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Tus Options
      tags:
      - uploads
    post:
      operationId: tus_create_v1_uploads_post
      parameters:
      - description: the tus version
        in: header
        name: Tus-Resumable
        required: true
        schema:
          enum:
          - 1.0.0
          type: string
      - description: the upload's size in bytes
        in: header
        name: Upload-Length
        required: true
        schema:
          description: bytes; an Upload-Length over Tus-Max-Size is refused (413)
          maximum: 9223372036854775807
          minimum: 0
          type: integer
      - description: 'tus metadata: ''key base64,key2 base64'' (filename...)'
        in: header
        name: Upload-Metadata
        required: false
        schema:
          type: string
      - description: 'creation-with-upload: ''sha256 <base64 digest>'' of the body'
        in: header
        name: Upload-Checksum
        required: false
        schema:
          type: string
      requestBody:
        content:
          application/offset+octet-stream:
            schema:
              format: binary
              type: string
        required: false
      responses:
        '201':
          description: created; Location names the upload
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a tus header is malformed (Upload-Length, Upload-Offset, Upload-Metadata, Upload-Checksum)
            (codes: bad_request, invalid_upload)'
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '412':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Tus-Resumable: 1.0.0 missing or another version (codes: precondition_failed)'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Upload-Length over Tus-Max-Size, or a creation-with-upload body longer than Upload-Length
            (codes: payload_too_large)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'invalid request body or data (validation_error, invalid_request, invalid_data)
            (codes: invalid_data, invalid_request, validation_error)'
        '460':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'creation-with-upload: the body does not match Upload-Checksum (codes: checksum_mismatch)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Tus Create
      tags:
      - uploads
  /v1/uploads/{upload_id}:
    delete:
      operationId: tus_delete_v1_uploads__upload_id__delete
      parameters:
      - in: path
        name: upload_id
        required: true
        schema:
          title: Upload Id
          type: string
      - description: the tus version
        in: header
        name: Tus-Resumable
        required: true
        schema:
          enum:
          - 1.0.0
          type: string
      responses:
        '204':
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a tus header is malformed (Upload-Length, Upload-Offset, Upload-Metadata, Upload-Checksum)
            (codes: bad_request, invalid_upload)'
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '412':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Tus-Resumable: 1.0.0 missing or another version (codes: precondition_failed)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Tus Delete
      tags:
      - uploads
    get:
      description: 'Not part of tus: the upload''s state as JSON.'
      operationId: upload_info_v1_uploads__upload_id__get
      parameters:
      - in: path
        name: upload_id
        required: true
        schema:
          title: Upload Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/UploadRead'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the upload has expired (codes: gone)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Upload Info
      tags:
      - uploads
    head:
      operationId: tus_head_v1_uploads__upload_id__head
      parameters:
      - in: path
        name: upload_id
        required: true
        schema:
          title: Upload Id
          type: string
      - description: the tus version
        in: header
        name: Tus-Resumable
        required: true
        schema:
          enum:
          - 1.0.0
          type: string
      responses:
        '200':
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a tus header is malformed (Upload-Length, Upload-Offset, Upload-Metadata, Upload-Checksum)
            (codes: bad_request, invalid_upload)'
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the upload has expired (codes: gone)'
        '412':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Tus-Resumable: 1.0.0 missing or another version (codes: precondition_failed)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Tus Head
      tags:
      - uploads
    patch:
      operationId: tus_patch_v1_uploads__upload_id__patch
      parameters:
      - in: path
        name: upload_id
        required: true
        schema:
          title: Upload Id
          type: string
      - description: the tus version
        in: header
        name: Tus-Resumable
        required: true
        schema:
          enum:
          - 1.0.0
          type: string
      - description: the offset this chunk starts at
        in: header
        name: Upload-Offset
        required: true
        schema:
          description: bytes; an Upload-Length over Tus-Max-Size is refused (413)
          maximum: 9223372036854775807
          minimum: 0
          type: integer
      - description: '''sha256 <base64 digest>'' of this chunk'
        in: header
        name: Upload-Checksum
        required: false
        schema:
          type: string
      requestBody:
        content:
          application/offset+octet-stream:
            schema:
              format: binary
              type: string
        required: true
      responses:
        '204':
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'a tus header is malformed (Upload-Length, Upload-Offset, Upload-Metadata, Upload-Checksum)
            (codes: bad_request, invalid_upload)'
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'missing, unknown or revoked API key (codes: unauthorized)'
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'not found (also: belongs to another studio) (codes: not_found)'
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Upload-Offset does not match (codes: conflict)'
        '410':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the upload has expired (codes: gone)'
        '412':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Tus-Resumable: 1.0.0 missing or another version (codes: precondition_failed)'
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'the chunk goes past Upload-Length (codes: payload_too_large)'
        '415':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Content-Type is not application/offset+octet-stream (codes: unsupported_media_type)'
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'Validation Error (codes: invalid_data, invalid_request, validation_error)'
        '460':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'checksum mismatch; the chunk was discarded (codes: checksum_mismatch)'
        '500':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
          description: 'internal error (codes: internal_error)'
      summary: Tus Patch
      tags:
      - uploads
