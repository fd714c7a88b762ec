openapi: 3.0.3
info:
  title: zoo checkpoint service
  version: "1"
  description: >
    Policies and predictive costs of the checkpoints that `zoo serve --checkpoints DIR` finds in
    DIR (DIR/<name>.safetensors and DIR/<name>/last.safetensors), by name. Observations are raw
    env observations; the server applies each checkpoint's normaliser. Every error is a 4xx with
    a JSON body {"error": "..."}.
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
          $ref: "#/components/responses/Error"
        "404":
          $ref: "#/components/responses/Error"
        "413":
          $ref: "#/components/responses/Error"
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
          $ref: "#/components/responses/Error"
        "404":
          $ref: "#/components/responses/Error"
        "413":
          $ref: "#/components/responses/Error"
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
    Error:
      description: What was wrong with the request.
      content:
        application/json:
          schema:
            $ref: "#/components/schemas/Error"
  schemas:
    Row:
      type: array
      minItems: 1
      items:
        type: number
    Rows:
      description: One row, or a non-empty batch of rows of equal length (at most 4096).
      oneOf:
        - $ref: "#/components/schemas/Row"
        - type: array
          minItems: 1
          maxItems: 4096
          items:
            $ref: "#/components/schemas/Row"
    ActRequest:
      type: object
      required: [model, obs]
      additionalProperties: false
      properties:
        model:
          type: string
          pattern: "^[A-Za-z0-9_-][A-Za-z0-9._-]*$"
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
          type: string
          pattern: "^[A-Za-z0-9_-][A-Za-z0-9._-]*$"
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
      required: [name, env, algorithm, particles, iteration, env_steps, eval_return]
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
