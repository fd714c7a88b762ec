openapi: 3.0.3
info:
  title: zoo checkpoint service
  version: "1"
  description: >
    Policies and predictive costs of the checkpoints that `zoo serve --checkpoints DIR` finds in
    DIR (DIR/<name>.safetensors and DIR/<name>/last.safetensors), by name. Observations are raw
    env observations; the server applies each checkpoint's normaliser. Every error is a 4xx with
    a JSON body {"error": "..."}.

    What this contract cannot say of a request by its schema alone, because it depends on the
    model named: each observation row has the model's `obs_dim` values and each action row its
    `act_dim`, every action value lies within the model's `action_low`..`action_high`, and `/cost`
    takes as many action rows as observation rows. `GET /models` gives each model's widths and
    bounds; a request that breaks them is answered 400. A model without discriminator particles
    (an expert) is answered 400 on `/cost`.
paths:
  /act:
    post:
      summary: Actions of a model's policy for one observation or a batch.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/ActRequest"
      responses:
        "200":
          description: One action row per observation row.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/ActResponse"
        "400":
          $ref: "#/components/responses/BadRequest"
        "404":
          $ref: "#/components/responses/UnknownModel"
        "413":
          $ref: "#/components/responses/TooLarge"
  /cost:
    post:
      summary: The predictive cost (1/K) Σ_k log D_k(s, a) of a GAIL/BGAIL model's particles.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: "#/components/schemas/CostRequest"
      responses:
        "200":
          description: Per pair, the cost, its negation as the policy's reward, each particle's log D_k, and their spread.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/CostResponse"
        "400":
          $ref: "#/components/responses/BadRequest"
        "404":
          $ref: "#/components/responses/UnknownModel"
        "413":
          $ref: "#/components/responses/TooLarge"
  /models:
    get:
      summary: The served models.
      responses:
        "200":
          description: One entry per model.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/ModelList"
  /healthz:
    get:
      summary: Liveness.
      responses:
        "200":
          description: The server is up.
          content:
            application/json:
              schema:
                $ref: "#/components/schemas/Health"
components:
  responses:
    BadRequest:
      description: >
        The request is malformed or does not fit the model: the body is not JSON or not this
        schema, a row is empty, ragged or of the wrong width for the model, a value is not a
        finite number within ±1e6 (actions: within the model's bounds), a batch has more than 4096
        rows, /cost's observations and actions differ in row count, or the model has no particles.
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
    UnknownModel:
      description: No served model has this name (GET /models lists them).
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
    TooLarge:
      description: The body is larger than the server's limit (zoo serve --body-limit; 4 MiB by default).
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
  schemas:
    Row:
      description: One observation or action; its width is the model's obs_dim or act_dim.
      type: array
      minItems: 1
      items:
        type: number
        minimum: -1000000
        maximum: 1000000
    Rows:
      description: One row, or a non-empty batch of rows of equal length (at most 4096).
      oneOf:
        - $ref: "#/components/schemas/Row"
        - type: array
          minItems: 1
          maxItems: 4096
          items:
            $ref: "#/components/schemas/Row"
    ModelName:
      type: string
      minLength: 1
      maxLength: 128
      pattern: "^[A-Za-z0-9_-][A-Za-z0-9._-]*$"
    ActRequest:
      type: object
      required: [model, obs]
      additionalProperties: false
      properties:
        model:
          $ref: "#/components/schemas/ModelName"
        obs:
          $ref: "#/components/schemas/Rows"
        deterministic:
          type: boolean
          default: true
    ActResponse:
      type: object
      required: [actions]
      properties:
        actions:
          type: array
          items:
            $ref: "#/components/schemas/Row"
    CostRequest:
      type: object
      required: [model, obs, actions]
      additionalProperties: false
      properties:
        model:
          $ref: "#/components/schemas/ModelName"
        obs:
          $ref: "#/components/schemas/Rows"
        actions:
          $ref: "#/components/schemas/Rows"
    CostResponse:
      type: object
      required: [cost, reward, particles, std]
      properties:
        cost:
          type: array
          items:
            type: number
        reward:
          type: array
          items:
            type: number
        particles:
          type: array
          items:
            $ref: "#/components/schemas/Row"
        std:
          type: array
          items:
            type: number
    ModelInfo:
      type: object
      required: [name, env, algorithm, particles, iteration, env_steps, eval_return, obs_dim, act_dim, action_low, action_high]
      properties:
        name:
          type: string
        env:
          type: string
        algorithm:
          type: string
        particles:
          type: integer
        iteration:
          type: integer
        env_steps:
          type: integer
        eval_return:
          type: number
          nullable: true
        obs_dim:
          description: The width of an observation row.
          type: integer
        act_dim:
          description: The width of an action row.
          type: integer
        action_low:
          description: Per action dimension, the least value /cost accepts.
          type: array
          items:
            type: number
        action_high:
          description: Per action dimension, the greatest value /cost accepts.
          type: array
          items:
            type: number
    ModelList:
      type: object
      required: [models]
      properties:
        models:
          type: array
          items:
            $ref: "#/components/schemas/ModelInfo"
    Health:
      type: object
      required: [status, models]
      properties:
        status:
          type: string
          enum: [ok]
        models:
          type: integer
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: string
